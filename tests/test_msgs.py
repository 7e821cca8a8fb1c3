"""phev_msgs: every type goes through rclpy in-process and through an MCAP bag.

The bag is written with rosbags (phev_core.bag_types) and read back with the `mcap`
reader and mcap-ros2-support, the way Foxglove and other tools will read our bags.
"""

import array
import json
import math
import time
from pathlib import Path

import pytest
import rclpy
from ament_index_python.packages import get_package_share_directory
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from phev_msgs.msg import DischargePlan, PlantState, PowertrainCommand
from phev_msgs.srv import ComputePlan


def sample_state():
    msg = PlantState()
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = 12, 340_000_000, 'base_link'
    msg.step, msg.position_m, msg.speed_mps, msg.speed_reference_mps = 1234, 1520.5, 13.9, 14.1
    msg.acceleration_mps2, msg.grade_rad, msg.wheel_torque_demand_nm = 0.4, 0.021, 812.0
    msg.soc, msg.battery_current_a, msg.battery_voltage_v, msg.battery_power_w = 0.512, 61.3, 221.4, 13571.8
    msg.engine_on, msg.gear, msg.engine_speed_radps, msg.engine_torque_nm = True, 3, 204.0, 88.0
    msg.motor_speed_radps, msg.motor_torque_nm, msg.brake_torque_nm = 203.9, 41.0, 0.0
    msg.fuel_rate_kgps, msg.fuel_used_kg, msg.ah_throughput_ah, msg.engine_starts = 7.1e-4, 0.21, 3.4, 5
    msg.fault_flags = PlantState.FAULT_COMMAND_CLIPPED | PlantState.FAULT_BATTERY_LIMIT
    msg.fault_count, msg.trip_finished = 2, False
    return msg


def sample_command():
    msg = PowertrainCommand()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 340_000_000
    msg.step, msg.engine_on = 1234, True
    msg.engine_torque_reference_nm, msg.motor_torque_reference_nm = 88.0, 41.0
    msg.equivalence_factor = -36.3
    msg.strategy = PowertrainCommand.STRATEGY_CDCS
    msg.fallback, msg.fallback_reason = True, 'no plan received yet'
    return msg


def sample_plan():
    msg = DischargePlan()
    msg.header.stamp.sec = 99
    msg.route_id, msg.method = 'hilly_cd', DischargePlan.METHOD_DYNAMIC_PROGRAMMING
    msg.segment_boundaries_m = [0.0, 100.0, 200.0, 300.0]
    msg.boundary_altitude_m = [211.0, 212.5, 214.0, 213.0]
    msg.boundary_speed_mps = [0.0, 10.0, 14.0, 13.0]
    msg.segment_speed_mps = [8.0, 12.0, 13.5]
    msg.segment_grade_rad = [0.015, 0.015, -0.01]
    msg.segment_time_s = [12.5, 8.3, 7.4]
    msg.initial_soc, msg.final_soc = 0.4, 0.3
    msg.soc_reference = [0.4, 0.37, 0.33, 0.3]
    msg.lambda0 = -36.3
    msg.soc_grid = array.array('f', [0.25, 0.5, 0.75])
    msg.cost_to_go = array.array('f', [float(i) for i in range(12)])
    msg.predicted_fuel_kg, msg.predicted_cost_eur = 0.41, 1.03
    msg.solver, msg.status, msg.solve_time_s = 'numpy-dp', 'optimal', 0.54
    return msg


def sample_request():
    return ComputePlan.Request(route_id='hilly_cd', method=DischargePlan.METHOD_CONVEX_DETAILED,
                               position_m=5200.0, soc=0.36, final_soc=0.3)


def sample_response():
    return ComputePlan.Response(success=True, message='re-planned from segment 52', plan=sample_plan())


SAMPLES = {
    'phev_msgs/msg/PlantState': sample_state,
    'phev_msgs/msg/PowertrainCommand': sample_command,
    'phev_msgs/msg/DischargePlan': sample_plan,
    'phev_msgs/srv/ComputePlan_Request': sample_request,
    'phev_msgs/srv/ComputePlan_Response': sample_response,
}


def assert_same(reference, other):
    """``other`` (decoded by rosbags or mcap-ros2) carries every field of the rclpy ``reference``."""
    if hasattr(reference, 'get_fields_and_field_types'):
        for name in reference.get_fields_and_field_types():
            assert_same(getattr(reference, name), getattr(other, name))
    elif isinstance(reference, (list, tuple, array.array)) or hasattr(reference, 'tolist'):
        reference = reference.tolist() if hasattr(reference, 'tolist') else list(reference)
        other = other.tolist() if hasattr(other, 'tolist') else list(other)
        assert len(reference) == len(other)
        for x, y in zip(reference, other):
            assert_same(x, y)
    elif isinstance(reference, float):
        assert math.isclose(reference, other, rel_tol=1e-6), (reference, other)  # float32 arrays round
    else:
        assert reference == other


@pytest.fixture
def ros_context():
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.shutdown(context=context)


@pytest.mark.parametrize('msg_class', [PlantState, PowertrainCommand, DischargePlan])
def test_publish_and_receive_in_process(ros_context, msg_class):
    sample = {PlantState: sample_state, PowertrainCommand: sample_command, DischargePlan: sample_plan}[msg_class]()
    node = rclpy.create_node('msgs_test', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    received = []
    publisher = node.create_publisher(msg_class, '/test/topic', qos)
    publisher.publish(sample)  # before the subscriber exists: transient_local delivers it
    node.create_subscription(msg_class, '/test/topic', received.append, qos)
    deadline = time.monotonic() + 10.0
    while not received and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    node.destroy_node()
    assert received, f'{msg_class.__name__} not received within 10 s'
    assert received[0] == sample


def test_service_in_process(ros_context):
    node = rclpy.create_node('srv_test', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)

    def serve(request, response):
        response.success = request.soc > request.final_soc
        response.message = f'from {request.position_m:.0f} m'
        response.plan = sample_plan()
        return response
    node.create_service(ComputePlan, '/test/compute_plan', serve)
    client = node.create_client(ComputePlan, '/test/compute_plan')
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(sample_request())
    executor.spin_until_future_complete(future, timeout_sec=10.0)
    node.destroy_node()
    response = future.result()
    assert response.success and response.message == 'from 5200 m' and response.plan == sample_plan()


def test_mcap_round_trip_of_every_type(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer

    from phev_core.bag_types import typestore

    store = typestore()
    bag = tmp_path / 'all_types'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for index, (typename, make) in enumerate(SAMPLES.items()):
            conn = writer.add_connection(f'/test/t{index}', typename, typestore=store)
            # raw CDR exactly as rclpy serialises it (what the recorder will store)
            writer.write(conn, (index + 1) * 10 ** 9, serialize_message(make()))
    decoded = {}
    with open(next(bag.glob('*.mcap')), 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages():
            decoded[schema.name] = msg
    assert decoded.keys() == SAMPLES.keys()
    for typename, make in SAMPLES.items():
        assert_same(make(), decoded[typename])
        # rosbags deserialises what rclpy serialised, too
        raw = serialize_message(make())
        assert_same(make(), store.deserialize_cdr(raw, typename))


@pytest.mark.parametrize('name', ['PlantState', 'PowertrainCommand', 'DischargePlan'])
def test_bag_type_hash_matches_the_built_interface(name):
    from phev_core.bag_types import typestore

    share = Path(get_package_share_directory('phev_msgs'))
    built = json.loads((share / 'msg' / f'{name}.json').read_text())
    expected = next(entry['hash_string'] for entry in built['type_hashes']
                    if entry['type_name'] == f'phev_msgs/msg/{name}')
    assert typestore().hash_rihs01(f'phev_msgs/msg/{name}') == expected


def test_constants_for_strategies_and_methods():
    assert {PowertrainCommand.STRATEGY_SOC_REFERENCE, PowertrainCommand.STRATEGY_COST_TO_GO,
            PowertrainCommand.STRATEGY_CDCS} == {0, 1, 2}
    assert {DischargePlan.METHOD_CONVEX_DETAILED, DischargePlan.METHOD_CONVEX_SIMPLIFIED,
            DischargePlan.METHOD_DYNAMIC_PROGRAMMING} == {0, 1, 2}
