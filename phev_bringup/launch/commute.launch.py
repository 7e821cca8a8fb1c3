"""Launch planner, ECMS and plant nodes (and optionally the recorder) for one trip
(ROS 2 Jazzy with `launch` installed).

    ros2 launch phev_bringup commute.launch.py scenario:=bags/hilly_cd/scenario.yaml \\
        trip_bag:=bags/hilly_cd/trip_024 strategy:=soc_reference method:=detailed record:=runs/trip_024

Parameters come from phev_comparison's config/commute.yaml (shared with the `commute` runner); the launch
arguments override them. The initial SoC is the scenario's (``initial_soc`` overrides
it). Start order does not matter: the ECMS creates its command publisher only once it
has its plan, and the plant starts the trip only when it sees that publisher, so the
plan is used from the first step. ``record`` (a bag directory that does not exist yet)
adds the recorder, which closes the bag after the last state or on Ctrl-C. The launch
ends when the plant's trip does (the plant exits; the planner and ECMS are then stopped).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from phev_core.plan import PLAN_METHODS
from phev_core.scenario import load_scenario
from phev_ecms.equivalence import LAWS


def nodes(context):
    config = os.path.join(get_package_share_directory('phev_comparison'), 'config', 'commute.yaml')
    value = lambda name: LaunchConfiguration(name).perform(context)
    scenario = load_scenario(value('scenario'))
    initial_soc = float(value('initial_soc')) if value('initial_soc') else scenario.initial_soc
    sim_time = {'use_sim_time': True}
    plant = Node(package='phev_plant_sim', executable='plant_node', name='plant',
                 parameters=[config, {'trip_bag': value('trip_bag'), 'initial_soc': initial_soc,
                                      'state_subscribers': 2 if value('record') else 1}])
    launched = [
        Node(package='phev_planner', executable='planner_node', name='planner',
             parameters=[config, sim_time, {'scenario': value('scenario'), 'method': value('method')}]),
        Node(package='phev_ecms', executable='ecms_node', name='ecms',
             parameters=[config, {'strategy': value('strategy'), 'final_soc': scenario.final_soc,
                                  'command_subscribers': 2 if value('record') else 1}]),
        plant,
    ]
    if value('record'):
        launched.append(Node(package='phev_comparison', executable='recorder', name='recorder',
                             parameters=[sim_time, {'out': value('record')}]))
    # the trip is over when the plant exits: stop the nodes that would otherwise wait for the next one
    ends = RegisterEventHandler(OnProcessExit(target_action=plant,
                                              on_exit=[EmitEvent(event=Shutdown(reason='the trip is finished'))]))
    return launched + [ends]


def generate_launch_description():
    arguments = [
        DeclareLaunchArgument('scenario', description='scenario YAML (the planner fits its training trips)'),
        DeclareLaunchArgument('trip_bag', description='trip bag the plant replays'),
        DeclareLaunchArgument('strategy', default_value='soc_reference', description=' | '.join(LAWS)),
        DeclareLaunchArgument('method', default_value='detailed',
                              description='plan method: ' + ' | '.join(PLAN_METHODS)),
        DeclareLaunchArgument('initial_soc', default_value='', description="SoC at the start ('' = the scenario's)"),
        DeclareLaunchArgument('record', default_value='',
                              description="bag directory to record the run into ('' = none)"),
    ]
    return LaunchDescription(arguments + [OpaqueFunction(function=nodes)])
