"""ecms_node in-process with the plant node in lockstep and the planner node."""

import math
import time

import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message

from conftest import BAGS
from phev_core.trip_bag import read_trip_bag, write_trip_bag
from phev_core import topics
from phev_ecms.ecms_node import EcmsNode
from phev_msgs.msg import PlantState, PowertrainCommand
from phev_planner.planner_node import PlannerNode
from phev_core.node_support import make_executor
from phev_core.trip import trip_segment
from phev_plant_sim.plant_node import PlantNode


@pytest.fixture(scope='module')
def short_bag(tmp_path_factory):
    trip = trip_segment(read_trip_bag(BAGS / 'hilly_cd' / 'trip_024'), 30.0)
    return write_trip_bag(trip, tmp_path_factory.mktemp('bags') / 'short')


def drive_to_the_end(executor, plant):
    """Spin until ``plant`` has driven its trip (120 s at most), then the last answers."""
    deadline = time.monotonic() + 120.0
    while not plant.done and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    for _ in range(20):
        executor.spin_once(timeout_sec=0.01)
    assert plant.done


def run(bag, strategy='soc_reference', with_plan=True, method='detailed', route='hilly_cd', plant_route=''):
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes = []
    try:
        executor = make_executor(context)
        if with_plan:
            planner = PlannerNode(context=context, parameter_overrides=[
                Parameter('scenario', value=str(BAGS / route / 'scenario.yaml')),
                Parameter('method', value=method)])
            nodes.append(planner)
            executor.add_node(planner)
            for _ in range(5):
                executor.spin_once(timeout_sec=0.05)      # the plan is out before the ECMS starts
        ecms = EcmsNode(context=context, parameter_overrides=[Parameter('strategy', value=strategy),
                                                             Parameter('plan_wait_s', value=1.0)])
        plant = PlantNode(context=context, parameter_overrides=[
            Parameter('trip_bag', value=str(bag)), Parameter('initial_soc', value=0.40),
            Parameter('route_id', value=plant_route)])
        commands = []
        recorder = rclpy.create_node('listener', context=context)
        recorder.create_subscription(PowertrainCommand, topics.COMMAND.name,
                                     lambda msg: commands.append(serialize_message(msg)), topics.COMMAND.qos_profile())
        nodes += [ecms, plant, recorder]
        for node in (ecms, plant, recorder):
            executor.add_node(node)
        drive_to_the_end(executor, plant)
        result = plant.plant.result()
        executor.shutdown()
        return [deserialize_message(raw, PowertrainCommand) for raw in commands], result, plant
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)


def test_plan_published_before_the_ecms_starts_is_used(short_bag):
    commands, result, plant = run(short_bag)
    assert len(commands) == plant.plant.steps                # every state is answered, the last one too
    assert [c.step for c in commands] == list(range(len(commands)))
    assert not any(c.fallback for c in commands)
    assert all(c.strategy == PowertrainCommand.STRATEGY_SOC_REFERENCE for c in commands)
    assert all(c.equivalence_factor < 0 for c in commands)
    assert result.fault_steps < 0.05 * len(commands)
    assert plant.timeouts == 0 and plant.stale_commands == 0


def test_without_a_plan_it_falls_back_to_cdcs_and_flags_it(short_bag):
    commands, result, _ = run(short_bag, with_plan=False)
    assert commands and all(c.fallback and c.strategy == PowertrainCommand.STRATEGY_CDCS for c in commands)
    assert all(c.fallback_reason == 'no plan received yet' for c in commands)


def test_wrong_method_falls_back_and_rerun_is_identical(short_bag):
    commands, _, _ = run(short_bag, strategy='cost_to_go', method='simplified')
    assert all(c.fallback and 'does not serve cost_to_go' in c.fallback_reason for c in commands)
    first, _, _ = run(short_bag, strategy='cost_to_go', method='dp')
    second, _, _ = run(short_bag, strategy='cost_to_go', method='dp')
    assert not any(c.fallback for c in first)
    key = lambda c: (c.step, c.engine_on, c.engine_torque_reference_nm, c.motor_torque_reference_nm,
                     c.equivalence_factor)
    assert [key(c) for c in first] == [key(c) for c in second]


@pytest.mark.parametrize('plant_route, flagged', [('hilly_cd', True), ('', False)])
def test_a_plan_of_another_route_than_the_plants_trip_is_refused(short_bag, plant_route, flagged):
    """An expressway_ab plan while the plant replays a hilly_cd trip (its route_id on the
    latched trip topic): every command is CDCS, flagged, the reason naming both routes. A
    trip of unknown route cannot be checked: the plan is used."""
    commands, _, _ = run(short_bag, route='expressway_ab', plant_route=plant_route)
    assert commands
    if flagged:
        assert all(c.fallback and c.strategy == PowertrainCommand.STRATEGY_CDCS for c in commands)
        assert all("plan for route 'expressway_ab', but the plant replays a trip of route 'hilly_cd'"
                   in c.fallback_reason for c in commands)
    else:
        assert not any(c.fallback for c in commands)


def test_invalid_states_get_a_safe_flagged_answer(capfd):
    """Each invalid state is answered with the last valid command and flagged; the log warns
    once per kind of problem and counts the rest at the end (a warning per state, its values
    in the text, once filled an unread pipe and blocked the node)."""
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        ecms = EcmsNode(context=context, parameter_overrides=[Parameter('strategy', value='cdcs')])
        commands = []
        listener = rclpy.create_node('listener', context=context)
        listener.create_subscription(PowertrainCommand, topics.COMMAND.name, commands.append,
                                     topics.COMMAND.qos_profile())
        publisher = listener.create_publisher(PlantState, topics.STATE.name, topics.STATE.qos_profile())
        executor = make_executor(context)
        executor.add_node(ecms)
        executor.add_node(listener)
        deadline = time.monotonic() + 10
        while (publisher.get_subscription_count() == 0 or ecms.count_publishers('/phev/plant/state') == 0) \
                and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        states = []
        older = [(0.5 - 0.01 * k, 0.5, 10.0) for k in range(30)]     # a second plant's stamps, say
        for step, (stamp, soc, speed) in enumerate([(1.0, 0.5, 10.0), (1.01, float('nan'), 10.0),
                                                    (1.02, 0.5, -5.0), (0.5, 0.5, 10.0), (1.03, 0.5, 10.0)]
                                                   + older):
            msg = PlantState(step=step, soc=soc, speed_mps=speed, gear=3, motor_speed_radps=150.0,
                             wheel_torque_demand_nm=300.0)
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp), int(round((stamp % 1) * 1e9))
            states.append(msg)
            publisher.publish(msg)
            for _ in range(20):
                executor.spin_once(timeout_sec=0.01)
        assert len(commands) == 35
        assert [c.fallback for c in commands] == [False, True, True, True, False] + [True] * 30
        assert 'soc = nan' in commands[1].fallback_reason and 'speed_mps = -5.0' in commands[2].fallback_reason
        assert 'older than the last state' in commands[3].fallback_reason
        for bad in commands[1:4]:      # the last valid command is repeated
            assert (bad.engine_on, bad.motor_torque_reference_nm) == (commands[0].engine_on,
                                                                      commands[0].motor_torque_reference_nm)
            assert math.isfinite(bad.motor_torque_reference_nm)
        ecms.close()
        executor.shutdown()
    finally:
        rclpy.shutdown(context=context)
    log = capfd.readouterr().err
    warned = [line for line in log.splitlines() if 'invalid state answered with a safe command' in line]
    assert len(warned) == 3, log           # soc, speed_mps and stamp: one line each
    assert sum('older than the last state' in line for line in warned) == 1
    assert '33 invalid states and 0 controller failures were answered with a safe command' in log, log


def test_an_ecms_left_running_answers_the_next_trip_as_a_fresh_one(tmp_path):
    """One ECMS node serves two plants in turn (a trip, then another trip's plant on the same
    graph): the second trip's commands are those a fresh node gives it, not flagged as
    older than the first trip's last state nor priced from where the first trip ended."""
    trips = [trip_segment(read_trip_bag(BAGS / 'hilly_cd' / name), 20.0) for name in ('trip_024', 'trip_059')]
    bags = [write_trip_bag(trip, tmp_path / trip.name) for trip in trips]

    def drive(bags):
        context = rclpy.Context()
        rclpy.init(context=context)
        nodes = []
        try:
            executor = make_executor(context)
            planner = PlannerNode(context=context, parameter_overrides=[
                Parameter('scenario', value=str(BAGS / 'hilly_cd' / 'scenario.yaml'))])
            executor.add_node(planner)
            for _ in range(5):
                executor.spin_once(timeout_sec=0.05)
            ecms = EcmsNode(context=context, parameter_overrides=[Parameter('strategy', value='soc_reference')])
            commands = []
            listener = rclpy.create_node('listener', context=context)
            listener.create_subscription(PowertrainCommand, topics.COMMAND.name,
                                         lambda msg: commands.append(serialize_message(msg)),
                                         topics.COMMAND.qos_profile())
            nodes += [planner, ecms, listener]
            for node in (ecms, listener):
                executor.add_node(node)
            per_trip = []
            for bag in bags:
                plant = PlantNode(context=context, parameter_overrides=[
                    Parameter('trip_bag', value=str(bag)), Parameter('initial_soc', value=0.40)])
                executor.add_node(plant)
                drive_to_the_end(executor, plant)
                per_trip.append([deserialize_message(raw, PowertrainCommand) for raw in commands])
                commands.clear()
                executor.remove_node(plant)
                plant.destroy_node()
            executor.shutdown()
            return per_trip
        finally:
            for node in nodes:
                node.destroy_node()
            rclpy.shutdown(context=context)

    left_running = drive(bags)[1]
    fresh = drive(bags[1:])[0]
    assert len(left_running) == len(fresh) > 1900
    assert not any(c.fallback for c in left_running), [c.fallback_reason for c in left_running if c.fallback][:3]
    assert [(c.step, c.engine_on, c.equivalence_factor) for c in left_running] == \
        [(c.step, c.engine_on, c.equivalence_factor) for c in fresh]
