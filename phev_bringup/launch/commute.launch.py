"""Launch planner, ECMS and plant nodes for one trip (ROS 2 Jazzy with `launch` installed).

    ros2 launch phev_bringup commute.launch.py scenario:=bags/hilly_cd/scenario.yaml \
        trip_bag:=bags/hilly_cd/trip_024 strategy:=soc_reference method:=detailed initial_soc:=0.40

Parameters come from config/commute.yaml (shared with the `commute` runner), the launch
arguments override them. Record with `ros2 bag record -s mcap /phev/plan /phev/plant/state
/phev/ecms/command`, or use the runner, which composes the same nodes with its recorder.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from phev_core.plan import PLAN_METHODS
from phev_ecms.equivalence import LAWS


def generate_launch_description():
    config = os.path.join(get_package_share_directory('phev_bringup'), 'config', 'commute.yaml')
    arg = LaunchConfiguration
    arguments = [
        DeclareLaunchArgument('scenario', description='scenario YAML (the planner fits its training trips)'),
        DeclareLaunchArgument('trip_bag', description='trip bag the plant replays'),
        DeclareLaunchArgument('strategy', default_value='soc_reference', description=' | '.join(LAWS)),
        DeclareLaunchArgument('method', default_value='detailed', description='plan method: ' + ' | '.join(PLAN_METHODS)),
        DeclareLaunchArgument('initial_soc', default_value='0.85', description='SoC at the start of the trip'),
    ]
    sim_time = {'use_sim_time': True}
    return LaunchDescription(arguments + [
        Node(package='phev_planner', executable='planner_node', name='planner',
             parameters=[config, sim_time, {'scenario': arg('scenario'), 'method': arg('method')}]),
        Node(package='phev_ecms', executable='ecms_node', name='ecms',
             parameters=[config, sim_time, {'strategy': arg('strategy')}]),
        Node(package='phev_plant_sim', executable='plant_node', name='plant',
             parameters=[config, {'trip_bag': arg('trip_bag'), 'initial_soc': arg('initial_soc')}]),
    ])
