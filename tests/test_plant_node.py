"""plant_node in lockstep, in-process, against a trivial rule controller node."""

import struct
import time

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from conftest import BAGS
from phev_core.trip_bag import read_trip_bag, write_trip_bag
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_msgs.msg import PlantState, PowertrainCommand
from phev_core.node_support import make_executor
from phev_core import topics
from phev_core.trip import trip_segment
from phev_plant_sim.plant_node import PlantNode
from phev_plant_sim.rule_controller import RuleController


class RuleControllerNode(Node):
    """Answers every state with the rule controller's command, same stamp and step."""

    def __init__(self, context, skip_steps=()):
        super().__init__('rule_controller', context=context)
        vehicle = load_vehicle(default_vehicle_path())
        self.controller = RuleController(vehicle)
        self.skip_steps = set(skip_steps)
        self.states = []
        self.publisher = self.create_publisher(PowertrainCommand, topics.COMMAND.name, topics.COMMAND.qos_profile())
        self.create_subscription(PlantState, topics.STATE.name, self.on_state, topics.STATE.qos_profile())

    def on_state(self, msg):
        self.states.append(serialize_message(msg))
        if msg.trip_finished or msg.step in self.skip_steps:
            return
        command = self.controller(msg)
        out = PowertrainCommand()
        out.header = msg.header
        out.step = msg.step
        out.engine_on = command.engine_on
        out.engine_torque_reference_nm = float(command.engine_torque_nm)
        out.motor_torque_reference_nm = float(command.motor_torque_nm)
        out.strategy = PowertrainCommand.STRATEGY_CDCS
        out.fallback_reason = 'test rule controller'
        self.publisher.publish(out)


@pytest.fixture(scope='module')
def short_bag(tmp_path_factory):
    trip = trip_segment(read_trip_bag(BAGS / 'hilly_cd' / 'trip_021'), 20.0)
    return write_trip_bag(trip, tmp_path_factory.mktemp('bags') / 'short')


def run_lockstep(bag, skip_steps=(), timeout_s=1.0):
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        plant = PlantNode(context=context, parameter_overrides=[
            Parameter('trip_bag', value=str(bag)), Parameter('initial_soc', value=0.6),
            Parameter('command_timeout_s', value=timeout_s)])
        controller = RuleControllerNode(context, skip_steps)
        executor = make_executor(context)
        executor.add_node(controller)
        executor.add_node(plant)
        deadline = time.monotonic() + 120.0
        while not plant.done and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        for _ in range(20):  # deliver the last state
            executor.spin_once(timeout_sec=0.01)
        assert plant.done, 'trip did not finish within 120 s'
        result = plant.plant.result()
        executor.shutdown()
        plant.destroy_node()
        controller.destroy_node()
        return controller.states, result, plant
    finally:
        rclpy.shutdown(context=context)


def test_lockstep_is_deterministic_and_complete(short_bag):
    first, result, plant = run_lockstep(short_bag)
    second, _, _ = run_lockstep(short_bag)
    assert len(first) == plant.plant.steps == 2001
    from rclpy.serialization import deserialize_message
    states = [deserialize_message(raw, PlantState) for raw in first]
    again = [deserialize_message(raw, PlantState) for raw in second]
    # bit for bit in every field (the CDR bytes themselves carry uninitialised padding)
    values = lambda msg: [msg.header.stamp.sec, msg.header.stamp.nanosec] + [
        struct.pack('<d', v) if isinstance(v, float) else v
        for v in (getattr(msg, name) for name in msg.get_fields_and_field_types() if name != 'header')]
    assert [values(s) for s in states] == [values(s) for s in again]
    assert [s.step for s in states] == list(range(len(states)))
    assert states[-1].trip_finished and not any(s.trip_finished for s in states[:-1])
    assert states[-1].header.stamp.sec == 20 and states[-1].header.stamp.nanosec == 0   # sim time
    assert states[-1].position_m == pytest.approx(read_trip_bag(short_bag).length_m, rel=0.01)
    assert result.fault_steps < 50


def test_lockstep_timeout_applies_limp_home_and_flags_it(short_bag):
    states, result, plant = run_lockstep(short_bag, skip_steps={100}, timeout_s=0.05)
    from rclpy.serialization import deserialize_message
    decoded = [deserialize_message(raw, PlantState) for raw in states]
    assert plant.timeouts == 1
    assert decoded[101].fault_flags & PlantState.FAULT_COMMAND_TIMEOUT
    assert decoded[-1].trip_finished


def test_stale_command_is_ignored_and_flagged(short_bag):
    class StaleFirst(RuleControllerNode):
        def on_state(self, msg):
            if msg.step == 50:
                stale = PowertrainCommand()
                stale.step = 49
                stale.motor_torque_reference_nm = 1e4
                self.publisher.publish(stale)
            super().on_state(msg)

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        plant = PlantNode(context=context, parameter_overrides=[
            Parameter('trip_bag', value=str(short_bag)), Parameter('initial_soc', value=0.6),
            Parameter('max_duration_s', value=2.0)])
        controller = StaleFirst(context)
        executor = make_executor(context)
        for node in (controller, plant):
            executor.add_node(node)
        deadline = time.monotonic() + 60.0
        while not plant.done and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
        from rclpy.serialization import deserialize_message
        states = [deserialize_message(raw, PlantState) for raw in controller.states]
        assert plant.stale_commands == 1
        assert states[51].fault_flags & PlantState.FAULT_COMMAND_STALE
        assert abs(states[51].motor_torque_nm) < 1000          # the stale 1e4 N m was not applied
        executor.shutdown()
    finally:
        rclpy.shutdown(context=context)


@pytest.mark.serial
def test_realtime_mode_runs_on_the_wall_clock(short_bag):
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        plant = PlantNode(context=context, parameter_overrides=[
            Parameter('trip_bag', value=str(short_bag)), Parameter('mode', value='realtime'),
            Parameter('max_duration_s', value=1.0), Parameter('command_timeout_s', value=0.2)])
        controller = RuleControllerNode(context)
        executor = make_executor(context)
        for node in (controller, plant):
            executor.add_node(node)
        start = time.time()
        deadline = time.monotonic() + 30.0
        while not plant.done and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        elapsed = time.time() - start
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
        from rclpy.serialization import deserialize_message
        states = [deserialize_message(raw, PlantState) for raw in controller.states]
        assert plant.done and states[-1].trip_finished and len(states) == 101
        assert elapsed >= 0.9                                    # paced by the 100 Hz timer
        stamps = [s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in states]
        assert abs(stamps[0] - start) < 5.0 and stamps[-1] - stamps[0] >= 0.9   # wall-clock stamps
        # the controller answered: most steps ran on its commands, not on the timeout rule
        assert plant.timeouts < 20
        executor.shutdown()
    finally:
        rclpy.shutdown(context=context)


def test_bad_trip_bag_parameter_is_a_clear_error(tmp_path):
    import subprocess

    from ament_index_python.packages import get_package_prefix

    exe = f"{get_package_prefix('phev_plant_sim')}/lib/phev_plant_sim/plant_node"
    result = subprocess.run([exe, '--ros-args', '-p', f'trip_bag:={tmp_path}/missing'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert f"{tmp_path}/missing: bag" in result.stderr and 'does not exist' in result.stderr
    assert 'Traceback' not in result.stderr


def test_an_integer_is_taken_for_a_double_parameter(short_bag):
    """`-p max_duration_s:=1` as a user types it (an integer on the command line) is the
    double 1.0, and the parameter stays a double."""
    context = rclpy.Context()
    rclpy.init(context=context, args=['plant_node', '--ros-args', '-p', 'max_duration_s:=1',
                                      '-p', f'trip_bag:={short_bag}'])
    try:
        plant = PlantNode(context=context)
        value = plant.get_parameter('max_duration_s')
        assert value.type_ == Parameter.Type.DOUBLE and value.value == 1.0
        assert plant.plant.steps == 101                      # 1 s of trip at 100 Hz: states 0..100
        result = plant.set_parameters([Parameter('command_timeout_s', value=2)])[0]
        assert not result.successful                         # a later set keeps the type: double only
        plant.destroy_node()
    finally:
        rclpy.shutdown(context=context)
