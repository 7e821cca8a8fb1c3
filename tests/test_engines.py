"""The two engines of the comparison give the same run bags: the same 30 s of a real
hilly_cd validation trip, each law, through the nodes in lockstep with the recorder
(``ros_engine.run_one``, the ROS engine) and through the compiled loop writing the bag
(``library_engine.run_library``). Every state and command message is equal field by
field (decoded by rclpy, compared as floats to the last bit), the plans and the bag
metadata are equal; what differs is said and bounded here: the log times (the recorder
logs on receipt) and the custom data's phev.engine."""

import numpy as np
import pytest
import yaml

from conftest import BAGS
from phev_comparison.library_engine import run_library
from phev_comparison.planning import plan_scenario
from phev_comparison.ros_engine import run_one
from phev_comparison.run_spec import RunSpec, shared_parameters
from phev_comparison.strategies import RUN_STRATEGIES, TABLE3_STRATEGIES
from phev_core.bag_reader import BagMessages, topic_rows
from phev_core.cache import Cache, default_cache_dir
from phev_core.topics import STATE

# end to end: the executables as separate processes (`make test-fast` leaves them out)
pytestmark = pytest.mark.end_to_end

SECONDS = 30.0


@pytest.fixture(scope='module')
def plans(tmp_path_factory):
    root = tmp_path_factory.mktemp('engines')
    # through the suite's cache (conftest's PHEV_CACHE_DIR): the same plans as the commutes' of
    # hilly_cd, computed once for whichever test needs them first
    scenario, paths = plan_scenario(BAGS / 'hilly_cd' / 'scenario.yaml', root, log=lambda text: None,
                                    methods={RUN_STRATEGIES[s].plan_method for s in TABLE3_STRATEGIES},
                                    cache=Cache(default_cache_dir()))
    return root, scenario, paths


def messages(bag):
    from rclpy.serialization import deserialize_message

    from phev_msgs.msg import DischargePlan, PlantState, PowertrainCommand

    classes = {'/phev/plant/state': PlantState, '/phev/ecms/command': PowertrainCommand, '/phev/plan': DischargePlan}
    topics, log_times = {}, {}
    for topic, _, log_time, raw in BagMessages(bag):
        topics.setdefault(topic, []).append(deserialize_message(raw, classes[topic]))
        log_times.setdefault(topic, []).append(log_time)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return info, topics, log_times


def both_engines(plans, strategy, tmp_path):
    root, scenario, paths = plans
    spec = lambda engine: RunSpec(
        name=f'trip_024_{strategy}', strategy=strategy, trip_bag=str(BAGS / 'hilly_cd' / 'trip_024'),
        plan_bag=str(paths[RUN_STRATEGIES[strategy].plan_method]), out_dir=str(tmp_path / engine / 'run'),
        initial_soc=scenario.initial_soc, max_duration_s=SECONDS, final_soc=scenario.final_soc)
    ros_result, _ = run_one(spec('ros'))
    library_result, _ = run_library(spec('library'), shared_parameters())
    return (ros_result, messages(tmp_path / 'ros' / 'run')), (library_result, messages(tmp_path / 'library' / 'run'))


def fields(msg):
    """Every field of an rclpy message, nested ones flattened, floats as their bits."""
    out = {}
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, 'get_fields_and_field_types'):
            out.update({f'{name}.{k}': v for k, v in fields(value).items()})
        elif isinstance(value, float):
            out[name] = np.float64(value).tobytes()
        else:
            out[name] = value
    return out


@pytest.mark.parametrize('strategy', TABLE3_STRATEGIES)
def test_both_engines_record_the_same_messages(plans, strategy, tmp_path):
    (ros_result, (ros_info, ros, ros_log)), (lib_result, (lib_info, lib, lib_log)) = both_engines(
        plans, strategy, tmp_path)
    steps = int(round(lib_result.duration_s / 0.01)) + 1           # the segment ends on the trip's last sample
    assert steps > 0.95 * SECONDS / 0.01
    assert len(lib['/phev/plant/state']) == len(lib['/phev/ecms/command']) == steps
    assert len(ros['/phev/plant/state']) == steps and len(ros['/phev/ecms/command']) >= steps - 1
    for topic in ('/phev/plant/state', '/phev/ecms/command'):
        for a, b in zip(ros[topic], lib[topic]):
            fa, fb = fields(a), fields(b)
            differing = {k: (fa[k], fb[k]) for k in fa if fa[k] != fb[k]}
            assert not differing, f'{topic} step {a.step}: {differing}'
    assert ros_result.fuel_kg == lib_result.fuel_kg and ros_result.final_soc == lib_result.final_soc
    # the plan as the planner serves it, at sim time 0
    assert len(ros['/phev/plan']) == len(lib['/phev/plan']) == 1
    assert fields(ros['/phev/plan'][0]) == fields(lib['/phev/plan'][0])
    # the same topics, types, QoS, type hashes and counts; custom data apart from the engine
    topics = lambda info: sorted((t['topic_metadata']['name'], t['topic_metadata']['type'],
                                  str(t['topic_metadata']['offered_qos_profiles']),
                                  t['topic_metadata']['type_description_hash'])
                                 for t in info['topics_with_message_count'])
    assert topics(ros_info) == topics(lib_info)
    assert ros_info['custom_data'].pop('phev.engine') == 'ros'
    assert lib_info['custom_data'].pop('phev.engine') == 'library'
    assert ros_info['custom_data'] == lib_info['custom_data']
    assert lib_info['custom_data']['phev.time_base'] == 'sim time: ns from the start of the trip'
    # what the run's law says it priced charge from and pulled to: CDCS the vehicle's own price
    # (-5.41, the ECMS node's default), a calibrated law the plan's lambda0 times its price scale,
    # the others the plan's; the calibration's own reference, the plan's, or none (cost-to-go)
    plan, law = lib['/phev/plan'][0], RUN_STRATEGIES[strategy].law
    calibrated = law.endswith('_calibrated')
    expected = -5.41 if law == 'cdcs' else plan.lambda0 * (plan.calibration_price_scale if calibrated else 1.0)
    assert float(lib_info['custom_data']['phev.law_lambda0']) == pytest.approx(expected, rel=1e-5)
    own = calibrated and len(plan.calibration_soc_reference) > 0
    source = 'calibration' if own else '' if law in ('cdcs', 'cost_to_go') else 'plan'
    assert lib_info['custom_data']['phev.law_reference'] == source
    assert ros_info['starting_time'] == lib_info['starting_time'] == {'nanoseconds_since_epoch': 0}
    # log times: the library logs each message at its stamp; the recorder on receipt, at the
    # sim time of the last /clock it had taken, at most one step behind
    stamps = np.arange(steps) * 10_000_000
    assert np.array_equal(lib_log['/phev/plant/state'], stamps) and np.array_equal(lib_log['/phev/ecms/command'],
                                                                                   stamps)
    behind = stamps - np.asarray(ros_log['/phev/plant/state'])
    assert behind.min() >= 0 and behind.max() <= 10_000_000


def test_the_fast_reader_gives_the_messages_of_the_careful_one(plans, tmp_path):
    root, scenario, paths = plans
    spec = RunSpec(name='r', strategy='cdcs', trip_bag=str(BAGS / 'hilly_cd' / 'trip_024'),
                   plan_bag=str(paths['detailed']), out_dir=str(tmp_path / 'run'), initial_soc=scenario.initial_soc,
                   max_duration_s=SECONDS, final_soc=scenario.final_soc)
    run_library(spec, shared_parameters())
    careful = [(t, raw) for topic, _, t, raw in BagMessages(tmp_path / 'run') if topic == '/phev/plant/state']
    rows, times = topic_rows(tmp_path / 'run', STATE)
    assert [t for t, _ in careful] == times.tolist()
    assert [raw for _, raw in careful] == [row.tobytes() for row in rows]


def test_write_rows_takes_arrays_of_cdr_rows_and_encoded_rows_alike(tmp_path):
    """RowsBagWriter.write_rows with a numpy array of CDR rows (MessageLayout.encode) and with
    the same messages as EncodedRows (MessageLayout.rows): both bags decode, with rosbags'
    own deserializer, to the values given."""
    from rosbags.rosbag2 import Reader

    from phev_core import topics
    from phev_core.bag_types import typestore
    from phev_core.bag_writer import RowsBagWriter
    from phev_core.cdr_layout import MessageLayout

    n = 2500                                     # several chunks of 100 kB: blocks encoded one by one
    steps = np.arange(n, dtype=np.int64)
    values = dict(header__stamp__sec=steps // 100, header__stamp__nanosec=(steps % 100) * 10_000_000, step=steps,
                  engine_on=steps % 3 == 0, engine_torque_reference_nm=0.5 * steps, motor_torque_reference_nm=-1.25,
                  equivalence_factor=-5.0 - 1e-3 * steps, strategy=4, fallback=False)
    layout = MessageLayout(topics.COMMAND.type, {'header.frame_id': 'base_link', 'fallback_reason': ''})
    store = typestore()
    for name, payloads in (('array', layout.encode(n, **values)), ('encoded', layout.rows(n, **values))):
        bag = tmp_path / name
        with RowsBagWriter(bag, {topics.COMMAND.absolute: (topics.COMMAND.type, topics.COMMAND.bag_qos())},
                       chunk_bytes=100_000) as writer:
            writer.write_rows([(topics.COMMAND.absolute, payloads, steps * 10_000_000)])
        with Reader(bag) as reader:
            messages = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages()]
        assert [m.step for m in messages] == steps.tolist()
        assert [m.engine_on for m in messages] == (steps % 3 == 0).tolist()
        assert [m.engine_torque_reference_nm for m in messages] == (0.5 * steps).tolist()
        assert {m.motor_torque_reference_nm for m in messages} == {-1.25}
        assert [m.equivalence_factor for m in messages] == (-5.0 - 1e-3 * steps).tolist()
        assert {(m.strategy, m.fallback, m.fallback_reason, m.header.frame_id) for m in messages} == \
            {(4, False, '', 'base_link')}
        assert [m.header.stamp.nanosec for m in messages[:3]] == [0, 10_000_000, 20_000_000]


def test_the_library_engine_refuses_a_plan_of_another_route(plans, tmp_path):
    """As the ECMS node refuses it: the hilly_cd plan labelled expressway_ab, on a hilly_cd
    trip (its route from the scenario.yaml of its folder), is refused in one line naming
    both routes, and no bag is written."""
    from dataclasses import replace

    from phev_core.errors import InputError
    from phev_core.plan import load_plan

    root, scenario, paths = plans
    other = replace(load_plan(paths['detailed'], (0.0, 1.0)), route_id='expressway_ab')
    other.stamp_ns = 1
    spec = RunSpec(name='trip_024_soc_ref_detailed', strategy='soc_ref_detailed',
                   trip_bag=str(BAGS / 'hilly_cd' / 'trip_024'), plan_bag=str(other.save(tmp_path / 'plan')),
                   out_dir=str(tmp_path / 'run'), initial_soc=scenario.initial_soc, max_duration_s=SECONDS,
                   final_soc=scenario.final_soc)
    with pytest.raises(InputError) as caught:
        run_library(spec, shared_parameters())
    assert "plan for route 'expressway_ab', but the plant replays a trip of route 'hilly_cd'" in str(caught.value)
    assert not (tmp_path / 'run').exists()
