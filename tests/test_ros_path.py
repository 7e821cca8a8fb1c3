"""The ROS 2 path as a user takes it: planner, ECMS, plant and recorder as separate
processes through their installed executables (what `ros2 run` starts), started in the
worst order (plant first, planner last); bags with one clock; clean stops on SIGINT and
SIGTERM; a killed runner's bags closed, a killed writer's bag recovered by `report`."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from ament_index_python.packages import get_package_prefix

from conftest import BAGS, ros_domain
from phev_core.bag_reader import BagMessages
from phev_core.bag_types import typestore
from phev_core.quasi_static import fit_quasi_static_model
from phev_core.trip import trip_segment
from phev_core.trip_bag import read_trip_bag, write_trip_bag
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_msgs.msg import PowertrainCommand
from phev_planner.methods import compute_plan
from phev_planner.scenario_route import fit_scenario_route
from phev_core.processes import die_with_parent

# end to end: the executables as separate processes (`make test-fast` leaves them out)
pytestmark = pytest.mark.end_to_end


def executable(package, name):
    return str(Path(get_package_prefix(package)) / 'lib' / package / name)


@pytest.fixture(scope='module')
def inputs(tmp_path_factory):
    """A 60 s segment of a real hilly_cd validation trip and the detailed plan of the route."""
    root = tmp_path_factory.mktemp('ros_path')
    trip = trip_segment(read_trip_bag(BAGS / 'hilly_cd' / 'trip_024'), 60.0)
    bag = write_trip_bag(trip, root / 'trip_024_60s')
    scenario, fit = fit_scenario_route(BAGS / 'hilly_cd' / 'scenario.yaml')
    plan = compute_plan(fit_quasi_static_model(load_vehicle(default_vehicle_path())), fit.model,
                        scenario.initial_soc, scenario.final_soc, 'detailed')
    plan.stamp_ns = 1
    return root, bag, plan.save(root / 'plan_detailed'), trip


def start(package, name, domain, *ros_args):
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    return subprocess.Popen([executable(package, name), '--ros-args', *ros_args], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=die_with_parent)


def wait_until_started(process, timeout_s=120.0, marker=b'strategy '):
    """Until the ECMS node ``process`` logs ``marker`` (by default its strategy: it is built and
    about to spin; on a fresh clone its import compiles the numba core first, which can take
    longer than any fixed sleep), then a second for its endpoints to be discovered."""
    import select

    deadline, seen, fd = time.monotonic() + timeout_s, b'', process.stderr.fileno()
    while time.monotonic() < deadline and process.poll() is None:
        ready, _, _ = select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
        if ready:
            seen += os.read(fd, 65536)       # raw reads: no line buffered out of select's sight
            if marker in seen:
                time.sleep(1.0)
                return
    pytest.fail(f'{process.args[0]} did not start within {timeout_s:.0f} s: {seen.decode(errors="replace")[-2000:]}')


def stop(process, signum):
    """Send ``signum``; the node must exit by itself within a second, without a traceback."""
    process.send_signal(signum)
    try:
        out, err = process.communicate(timeout=1.5)
    except subprocess.TimeoutExpired:
        process.kill()
        process.communicate()
        pytest.fail(f'{process.args[0]} still running 1.5 s after signal {signum}')
    assert process.returncode == 0, err[-2000:]
    assert 'Traceback' not in err
    return out, err


def read_bag(bag_dir):
    store = typestore()
    topics, log_times = {}, {}
    messages = BagMessages(bag_dir)
    for topic, msgtype, log_time, raw in messages:
        topics.setdefault(topic, []).append(store.deserialize_cdr(raw, msgtype))
        log_times.setdefault(topic, []).append(log_time)
    assert not messages.recovered, messages.recovered
    info = yaml.safe_load((Path(bag_dir) / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return info, topics, log_times


def mcap_log_times_in_file_order(path):
    from mcap.reader import make_reader

    times = {}
    with open(path, 'rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            times.setdefault(channel.topic, []).append(message.log_time)
    return times


def kill_left(processes):
    for process in processes:
        if process.poll() is None:
            process.kill()


def run_stack(inputs, mode, domain, run_dir, passive_listener=False, plant_args=(), logs=None, plant_code=0,
              controller_first=False):
    """The four executables as separate processes; returns the plant's and the ECMS's
    stderr (``logs``, a dict, gets every node's). ``passive_listener``: the recorder is started
    first and the plant is not told of it (state_subscribers 1), as a user's own `ros2 bag
    record` or Foxglove would be.
    ``plant_args``: more of the plant's parameters; ``plant_code``: the plant's exit code.
    ``controller_first``: the ECMS and the planner are started first and the plant only once
    the ECMS has its plan (by default the plant comes first, the planner a second later)."""
    root, bag, plan_bag, trip = inputs
    sim_time = 'true' if mode == 'lockstep' else 'false'
    recorder_args = ('phev_bringup', 'recorder', domain, '-p', f'out:={run_dir}', '-p', f'use_sim_time:={sim_time}')
    ecms_args = ('phev_ecms', 'ecms_node', domain, '-p', 'strategy:=soc_reference', '-p', f'use_sim_time:={sim_time}',
                 '-p', f'command_subscribers:={1 if passive_listener else 2}')
    planner_args = ('phev_planner', 'planner_node', domain, '-p', f'plan_file:={plan_bag}',
                    '-p', f'use_sim_time:={sim_time}')
    if controller_first:
        ecms, planner = start(*ecms_args), start(*planner_args)
        try:
            wait_until_started(ecms, marker=b'using ')    # its plan received: its command publisher is up
        except BaseException:
            kill_left((ecms, planner))
            raise
    if passive_listener:
        recorder = start(*recorder_args)
        time.sleep(2.0)                               # subscribed and discovered long before the nodes
    plant = start('phev_plant_sim', 'plant_node', domain, '-p', f'trip_bag:={bag}', '-p', f'mode:={mode}',
                  '-p', 'initial_soc:=0.40', '-p', f'state_subscribers:={1 if passive_listener else 2}', *plant_args)
    if not passive_listener:
        recorder = start(*recorder_args)
    if not controller_first:
        ecms = start(*ecms_args)
        time.sleep(1.0)                               # the ECMS is up long before the plan exists
        planner = start(*planner_args)
    try:
        plant_out, plant_err = plant.communicate(timeout=150)
        assert plant.returncode == plant_code, plant_err[-3000:]
        try:
            _, recorder.stderr_text = recorder.communicate(timeout=20)   # stops after the last state, bag closed
        except subprocess.TimeoutExpired:
            recorder.send_signal(signal.SIGINT)
            try:
                _, recorder_err = recorder.communicate(timeout=10)
                reaction = 'it closed its bag on SIGINT'
            except subprocess.TimeoutExpired:          # not even SIGINT: a stalled executor?
                recorder.kill()
                _, recorder_err = recorder.communicate()
                reaction = 'it ignored SIGINT for 10 s and was killed'
            store, states = typestore(), []
            for topic, msgtype, _, raw in BagMessages(run_dir):
                if topic == '/phev/plant/state':
                    states.append(store.deserialize_cdr(raw, msgtype))
            pytest.fail(f"recorder still running 20 s after the plant's end ({reaction}); its bag has {len(states)} "
                        f"states, the last step {states[-1].step if states else None}\n--- recorder:\n"
                        f"{recorder_err[-3000:]}"
                        f"\n--- plant:\n{plant_err[-3000:]}")
        assert recorder.returncode == 0
        _, ecms_err = stop(ecms, signal.SIGINT)
        _, planner_err = stop(planner, signal.SIGTERM)
        if logs is not None:
            logs.update(plant=plant_err, recorder=recorder.stderr_text, ecms=ecms_err, planner=planner_err)
    finally:
        kill_left((plant, recorder, ecms, planner))
    return plant_err, ecms_err


def check_run(run_dir, trip, realtime):
    info, topics, log_times = read_bag(run_dir)
    assert info['ros_distro'] == 'jazzy' and info['relative_file_paths'] == [f'{run_dir.name}_0.mcap']
    states, commands = topics['/phev/plant/state'], topics['/phev/ecms/command']
    assert len(topics['/phev/plan']) == 1
    steps = [s.step for s in states]
    assert steps == list(range(len(steps))) and states[-1].trip_finished
    assert len(steps) == int(round(trip.duration_s / 0.01)) + 1
    answered = [c.step for c in commands]
    assert len(answered) == len(set(answered)) and set(answered) <= set(steps)    # each state answered once at most
    unanswered = sorted(set(steps[:-1]) - set(answered))      # (the last state may end the run)
    if realtime:
        # On the wall clock the ECMS answers the newest state (KEEP_LAST 10 on its state
        # subscription): when the machine stalls (a 330 ms stall of all four processes was
        # seen on this VM, the plant then catching up 32 steps at once) the states it could
        # not take in time stay unanswered and the plant holds the last command (ZOH), as a
        # real controller's would be. A few such states are allowed; a silence of
        # command_timeout_s (limp-home) is not (below).
        assert len(unanswered) <= 0.05 * len(steps), (len(unanswered), unanswered[:20])
    else:
        assert not unanswered, unanswered[:20]                # lockstep: every state answered
    # the plan from the first step: no command ran the CDCS fallback, every one the SoC reference
    assert commands[0].step == 0 and not any(c.fallback for c in commands)
    assert all(c.strategy == PowertrainCommand.STRATEGY_SOC_REFERENCE for c in commands)
    timeouts = [s.step for s in states if s.fault_flags & 8]   # FAULT_COMMAND_TIMEOUT: limp-home
    assert not timeouts
    # one clock: log times non-decreasing per channel in the file, and the bag spans the trip
    for topic, times in mcap_log_times_in_file_order(run_dir / f'{run_dir.name}_0.mcap').items():
        assert np.all(np.diff(times) >= 0), topic
    if realtime:
        # stamped with their deadlines: exactly 10 ms apart on the wall clock
        stamps = np.array([s.header.stamp.sec * 1_000_000_000 + s.header.stamp.nanosec for s in states])
        assert np.all(np.diff(stamps) == 10_000_000)
        # and published on them: the recorder's receipt times keep the 10 ms grid with no drift.
        # Drift is a lag behind the deadlines that grows; a receipt held up by the recorder's
        # own process (a stall of the Python callback on a loaded CI machine) is not, and it
        # catches up. So the least lag over the last 2 s is compared with the least over the
        # first 2 s: a plant that stretched its clock by 0.1 % would add 13 ms over 13 s.
        lag = (np.asarray(log_times['/phev/plant/state'], np.int64) - stamps) / 1e6       # ms
        first, last = lag[:200], lag[-200:]
        assert last.min() - first.min() < 10.0, (first.min(), last.min())
        assert np.median(lag) < 50.0, np.median(lag)        # received about when due, not seconds late
        assert abs(info['starting_time']['nanoseconds_since_epoch'] * 1e-9 - time.time()) < 600   # wall clock
        assert info['custom_data']['phev.time_base'] == 'wall clock: UTC ns since the epoch'
    else:
        assert info['starting_time']['nanoseconds_since_epoch'] == 0             # sim time from 0, plan included
        assert info['custom_data']['phev.time_base'] == 'sim time: ns from the start of the trip'
        assert info['duration']['nanoseconds'] == pytest.approx(trip.duration_s * 1e9, abs=1e7)
        assert log_times['/phev/plant/state'][-1] == pytest.approx(trip.duration_s * 1e9, abs=1e7)
    return states, commands


def test_separate_processes_in_lockstep(inputs, tmp_path):
    run_dir = tmp_path / 'lockstep_run'
    logs = {}
    run_stack(inputs, 'lockstep', ros_domain(), run_dir, logs=logs)
    check_run(run_dir, inputs[3], realtime=False)
    # the plan came with its route's GPS geometry: the ECMS located the car by the plant's fix,
    # and trip_024 drives its route from the start (within tens of metres of the odometer)
    found = re.search(r"route position (\d+) m \(odometer (\d+) m\)", logs['ecms'])
    assert found, logs['ecms'][-2000:]
    route_position, odometer = map(int, found.groups())
    assert odometer > 300 and abs(route_position - odometer) < 100


def test_a_passive_listener_started_first_does_not_start_the_trip_before_the_controller(inputs, tmp_path):
    """A bag recorder subscribed to the states before the nodes start satisfies the plant's
    subscriber count; the plant still waits until the ECMS itself listens, so step 0 is
    answered with the plan: no limp-home, no timeout, no fallback. (The listener, not
    counted in state_subscribers, may join a few steps late: that is what the count is for. It
    subscribes to the states once the ECMS publishes, as the plant starts: on a busy machine
    that took longer than a 20 s trip in lockstep, about 1 s, and its bag held no state. A
    90 s trip gives it several seconds.)"""
    root, bag, plan_bag, trip = inputs
    short = trip_segment(trip, 90.0)
    run_dir = tmp_path / 'listened_run'
    plant_err, _ = run_stack((root, write_trip_bag(short, tmp_path / 'trip_90s'), plan_bag, short), 'lockstep',
                             ros_domain(), run_dir, passive_listener=True)
    assert 'limp-home' not in plant_err and '(0 stale commands, 0 timeouts)' in plant_err, plant_err[-3000:]
    _, topics, _ = read_bag(run_dir)
    states, commands = topics['/phev/plant/state'], topics['/phev/ecms/command']
    assert states and states[-1].trip_finished and not any(s.fault_flags & 8 for s in states)
    assert commands and not any(c.fallback for c in commands)
    assert all(c.strategy == PowertrainCommand.STRATEGY_SOC_REFERENCE for c in commands)


def test_the_plant_waits_for_its_controller_to_listen_whatever_else_subscribes(inputs, tmp_path):
    """The plant's start rule itself, made deterministic: the ECMS has its plan and its command
    publisher but never subscribes to the states (it waits for 3 command subscribers, there
    are 2), while a recorder listens to the states from before. The plant must not start:
    no state is published, nothing goes limp-home (it used to start on the recorder's count
    and run step 0 limp-home after 1 s)."""
    root, bag, plan_bag, trip = inputs
    domain = ros_domain()
    run_dir = tmp_path / 'never_started'
    recorder = start('phev_bringup', 'recorder', domain, '-p', f'out:={run_dir}', '-p', 'use_sim_time:=true')
    time.sleep(2.0)
    plant = start('phev_plant_sim', 'plant_node', domain, '-p', f'trip_bag:={bag}', '-p', 'initial_soc:=0.40')
    ecms = start('phev_ecms', 'ecms_node', domain, '-p', 'strategy:=soc_reference', '-p', 'use_sim_time:=true',
                 '-p', 'command_subscribers:=3')
    planner = start('phev_planner', 'planner_node', domain, '-p', f'plan_file:={plan_bag}', '-p', 'use_sim_time:=true')
    try:
        time.sleep(8.0)                   # ECMS up, plan received and used, its publisher discovered
        _, plant_err = stop(plant, signal.SIGINT)
        _, ecms_err = stop(ecms, signal.SIGINT)
        stop(recorder, signal.SIGINT)
        stop(planner, signal.SIGTERM)
    finally:
        kill_left((plant, recorder, ecms, planner))
    assert 'using detailed plan' in ecms_err, ecms_err[-2000:]
    assert 'limp-home' not in plant_err and 'controller ready' not in plant_err, plant_err[-2000:]
    assert 'waiting for a controller' in plant_err
    _, topics, _ = read_bag(run_dir)
    assert '/phev/plant/state' not in topics and len(topics['/phev/plan']) == 1


INCOMPATIBLE_LISTENER = '''
import rclpy, sys
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from phev_msgs.msg import PlantState
rclpy.init()
node = rclpy.create_node('incompatible_listener')
# transient_local asked of a volatile writer: never matched, but in the graph
node.create_subscription(PlantState, '/phev/plant/state', lambda msg: None,
                         QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                    reliability=ReliabilityPolicy.RELIABLE))
print('listening', flush=True)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
'''


def test_a_subscriber_that_never_matches_delays_the_start_by_at_most_two_seconds(inputs, tmp_path):
    """A state subscriber with a QoS the plant's writer cannot serve is in the graph but never
    matched: the plant waits START_MATCH_WAIT_S for it, says so, and drives the trip."""
    root, bag, plan_bag, trip = inputs
    short = trip_segment(trip, 10.0)
    domain = ros_domain()
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    listener = subprocess.Popen([sys.executable, '-c', INCOMPATIBLE_LISTENER], env=env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=die_with_parent)
    assert listener.stdout.readline().strip() == 'listening'
    try:
        # The case needs the listener in the plant's graph before the controller is ready. The
        # plant is a new participant and learns of the older listener when Fast DDS answers its
        # announcement, which on a loaded machine came 1.7 s late once (the plant's "requesting
        # incompatible QoS" line after its start): then the case did not happen, and the run
        # is repeated (at most twice more), not passed.
        short_bag = write_trip_bag(short, tmp_path / 'trip_10s')
        for attempt in range(3):
            run_dir = tmp_path / f'incompatible_{attempt}'
            plant_err, _ = run_stack((root, short_bag, plan_bag, short), 'lockstep', domain, run_dir)
            ready = plant_err.find('controller ready')
            seen = plant_err.find('requesting incompatible QoS')
            if 'not matched after' in plant_err or not (0 <= ready < seen):
                break
    finally:
        listener.send_signal(signal.SIGINT)
        try:
            listener.communicate(timeout=5)
        except subprocess.TimeoutExpired:
            listener.kill()
    assert '1 of 3 state subscribers not matched after 2 s (incompatible QoS?): starting without them' in plant_err, \
        plant_err[-3000:]                        # the ECMS, the recorder and the listener
    assert 'limp-home' not in plant_err and '(0 stale commands, 0 timeouts)' in plant_err
    check_run(run_dir, short, realtime=False)


def test_a_second_controller_on_the_domain_is_named_by_the_plant(inputs, tmp_path):
    """Another node publishing commands on the same ROS domain (another stack, or a node left
    running) is named in one warning line during the trip (checked every second): its
    commands would mix with the controller's (the flake of the separate-process tests was
    one of these). The stray has its command publisher but never listens (it waits for 3
    command subscribers), so the stack's own ECMS starts the trip and the warning comes at
    the start, whatever the timing."""
    root, bag, plan_bag, trip = inputs
    domain = ros_domain()
    other = start('phev_ecms', 'ecms_node', domain, '-r', '__node:=stray_ecms', '-p', 'strategy:=cdcs',
                  '-p', 'use_sim_time:=true', '-p', 'command_subscribers:=3')
    try:
        wait_until_started(other)
        plant_err, _ = run_stack(inputs, 'lockstep', domain, tmp_path / 'two_controllers')
    finally:
        stop(other, signal.SIGINT)
    warning = [line for line in plant_err.splitlines() if 'nodes publish on /phev/ecms/command' in line]
    assert len(warning) == 1, plant_err[-3000:]
    assert '2 nodes publish' in warning[0] and '/stray_ecms' in warning[0] and '/ecms' in warning[0]
    assert f'ROS domain {domain}?' in warning[0]


def test_a_second_controller_that_answers_fails_the_run(inputs, tmp_path):
    """An ECMS left running on the domain that answers every state too: each step then has
    a stale command (the second answer to a step already driven), and the run is not the
    controller's. The plant drives to the end, then fails (exit 1) in one line that says
    how many steps and names the publishers. The stack's ECMS has its plan before the plant
    starts: otherwise the stray (ready at once, as CDCS needs no plan) sometimes drove the
    whole 2 s lockstep trip alone before the stack's ECMS was ready, and no step was
    answered twice."""
    domain = ros_domain()
    other = start('phev_ecms', 'ecms_node', domain, '-r', '__node:=left_running_ecms', '-p', 'strategy:=cdcs',
                  '-p', 'use_sim_time:=true', '-p', 'command_subscribers:=2')
    try:
        wait_until_started(other)
        plant_err, _ = run_stack(inputs, 'lockstep', domain, tmp_path / 'two_answering', plant_code=1,
                                 controller_first=True)
    finally:
        stop(other, signal.SIGINT)
    errors = [line for line in plant_err.splitlines() if line.startswith('plant_node: error:')]
    assert len(errors) == 1, plant_err[-3000:]
    steps = inputs[3].duration_s * 100
    unanswered, total = (int(n) for n in errors[0].split('error: ')[1].split(' steps')[0].split(' of '))
    assert abs(total - steps) <= 1 and unanswered > 0.05 * total     # past the plant's tolerance (MAX_UNANSWERED_SHARE)
    assert '/left_running_ecms' in errors[0] and f'ROS domain {domain}?' in errors[0] and 'Traceback' not in plant_err


def test_a_second_plant_on_the_domain_stops_the_trip(inputs, tmp_path):
    """A real-time plant left running on the domain beside a lockstep trip: the stack's ECMS
    would answer its states too (in lockstep the trip then crawled, a second of limp-home per
    step), and a recorder would mix both plants' states in one bag. The plant stops the
    trip once it sees the other (checked at the start and every second) and fails (exit 1)
    in one line naming it."""
    root, bag, plan_bag, trip = inputs
    domain = ros_domain()
    other = start('phev_plant_sim', 'plant_node', domain, '-r', '__node:=left_running_plant', '-p', f'trip_bag:={bag}',
                  '-p', 'mode:=realtime', '-p', 'initial_soc:=0.40')
    stack = []
    try:
        # up and discoverable before the trip's plant looks (a fixed 2 s was too short under load:
        # the lockstep trip ran through before its plant saw this one)
        wait_until_started(other, marker=b'replaying ')
        plant = start('phev_plant_sim', 'plant_node', domain, '-p', f'trip_bag:={bag}', '-p', 'mode:=lockstep',
                      '-p', 'initial_soc:=0.40')
        stack = [plant, start('phev_ecms', 'ecms_node', domain, '-p', 'strategy:=soc_reference',
                              '-p', 'use_sim_time:=true'),
                 start('phev_planner', 'planner_node', domain, '-p', f'plan_file:={plan_bag}', '-p',
                       'use_sim_time:=true')]
        try:
            _, plant_err = plant.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            plant.send_signal(signal.SIGINT)
            kill_left(stack[1:] + [other])
            logs = '\n'.join(f"--- {name}:\n{process.communicate(timeout=10)[1][-2000:]}" for name, process
                             in zip(('plant', 'ecms', 'planner', 'left-running plant'), stack + [other]))
            pytest.fail(f"the plant still drove 60 s on:\n{logs}")
        for process in stack[1:]:
            stop(process, signal.SIGINT)
        if other.poll() is None:                    # it stops too once it sees this trip's plant
            other.send_signal(signal.SIGINT)
        _, other_err = other.communicate(timeout=10)
    finally:
        kill_left(stack + [other])
    assert 'Traceback' not in other_err, other_err[-3000:]
    assert plant.returncode == 1, plant_err[-3000:]
    errors = [line for line in plant_err.splitlines() if line.startswith('plant_node: error:')]
    assert len(errors) == 1 and 'Traceback' not in plant_err, plant_err[-3000:]
    assert errors[0].startswith('plant_node: error: stopped at step ') and f'of {round(trip.duration_s * 100) + 1}' \
        in errors[0], errors[0]
    assert '/left_running_plant' in errors[0] and f'ROS domain {domain}?' in errors[0]


def test_a_plan_of_another_route_is_refused_and_every_command_flagged(inputs, tmp_path):
    """The ECMS started without route_id (as README shows) and a plan of another route: the
    plant names its trip's route on its latched trip topic (here from the scenario.yaml of
    the trip bag's folder), the ECMS refuses the plan naming both routes and answers every
    state with CDCS, flagged."""
    from dataclasses import replace

    from phev_core.plan import load_plan

    root, bag, plan_bag, trip = inputs
    other = replace(load_plan(plan_bag, (0.0, 1.0)), route_id='expressway_ab')
    other.stamp_ns = 1
    other_bag = other.save(tmp_path / 'plan_of_expressway_ab')
    run_dir = tmp_path / 'wrong_route'
    plant_err, ecms_err = run_stack((root, BAGS / 'hilly_cd' / 'trip_024', other_bag, trip), 'lockstep',
                                    ros_domain(), run_dir, plant_args=('-p', 'max_duration_s:=10'))
    assert 'replaying trip_024 of route hilly_cd' in plant_err
    assert "plan for route 'expressway_ab', but the plant replays a trip of route 'hilly_cd'" in ecms_err, ecms_err
    _, topics, _ = read_bag(run_dir)
    commands = topics['/phev/ecms/command']
    assert len(commands) >= 1000 and all(c.fallback for c in commands)
    assert all(c.strategy == PowertrainCommand.STRATEGY_CDCS for c in commands)
    assert "a trip of route 'hilly_cd'" in commands[0].fallback_reason


@pytest.mark.serial
def test_separate_processes_in_realtime(inputs, tmp_path):
    root, bag, plan_bag, trip = inputs
    short = write_trip_bag(trip_segment(trip, 15.0), tmp_path / 'trip_15s')
    run_dir = tmp_path / 'realtime_run'
    logs = {}
    plant_err, _ = run_stack((root, short, plan_bag, trip_segment(trip, 15.0)), 'realtime', ros_domain(),
                             run_dir, logs=logs)
    try:
        states, _ = check_run(run_dir, trip_segment(trip, 15.0), realtime=True)
    except AssertionError as error:      # which node fell behind: their own accounts
        pytest.fail(f"{error}\n" + '\n'.join(f"--- {name}:\n{text[-2500:]}" for name, text in logs.items()))
    # the plant's own account of its deadlines, printed at the end of the trip
    summary = [line for line in plant_err.splitlines() if 'realtime:' in line]
    assert summary and f'realtime: {len(states)} steps, mean period' in summary[0], plant_err[-3000:]
    summary = summary[0]
    assert 'skipped steps 0' in summary and 'p99' in summary
    # the publish times' own mean period: within 0.2 % of 10 ms (deadlines kept, none stretched)
    period = float(summary.split('mean period ', 1)[1].split(' ms', 1)[0])
    assert period == pytest.approx(10.0, rel=0.002), summary


def wait_until_subscribed(states, timeout_s=30.0):
    """Until the recorder subscribes to the states (it does once it sees a controller)."""
    deadline = time.monotonic() + timeout_s
    while not states.get_subscription_count() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert states.get_subscription_count(), 'the recorder never subscribed to the states'


def test_a_recorder_whose_plant_goes_away_mid_trip_closes_its_bag(tmp_path):
    """A plant gone before its trip-finished state (crashed, stopped, or its last state
    lost while the recorder was held up) must not leave the recorder waiting for ever: it
    closes the bag with what it got and says so."""
    import rclpy
    from rclpy.node import Node
    from phev_core import topics
    from phev_msgs.msg import PlantState

    domain = ros_domain()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = Node('plant_stand_in', context=context)
        commands = node.create_publisher(PowertrainCommand, topics.COMMAND.name, topics.COMMAND.qos_profile())
        states = node.create_publisher(PlantState, topics.STATE.name, topics.STATE.qos_profile())
        recorder = start('phev_bringup', 'recorder', domain, '-p', f'out:={tmp_path / "bag"}')
        try:
            wait_until_subscribed(states)
            commands.publish(PowertrainCommand(step=0))
            for step in range(20):
                states.publish(PlantState(step=step))
                time.sleep(0.01)
            assert states.wait_for_all_acked(rclpy.duration.Duration(seconds=5.0))
            node.destroy_publisher(states)                # the plant goes away, no trip-finished state
            gone = time.monotonic()
            _, err = recorder.communicate(timeout=10)
        finally:
            kill_left((recorder,))
        assert recorder.returncode == 0 and 'Traceback' not in err, err[-2000:]
        assert time.monotonic() - gone < 5.0
        assert 'no node publishes /phev/plant/state any more' in err and 'the run is incomplete' in err, err[-2000:]
        _, topics_read, _ = read_bag(tmp_path / 'bag')     # closed: summary and metadata complete
        assert [s.step for s in topics_read['/phev/plant/state']] == list(range(20))
    finally:
        rclpy.try_shutdown(context=context)


def test_a_recorder_that_missed_the_whole_trip_closes_its_bag(tmp_path):
    """A recorder whose state subscription came as the trip started (it waits for the
    controller first) can miss all of a short lockstep trip: a plant seen on the state topic
    that went away before any state arrived must not leave it waiting for ever either."""
    import rclpy
    from rclpy.node import Node
    from phev_core import topics
    from phev_msgs.msg import PlantState

    domain = ros_domain()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = Node('plant_stand_in', context=context)
        node.create_publisher(PowertrainCommand, topics.COMMAND.name, topics.COMMAND.qos_profile())
        states = node.create_publisher(PlantState, topics.STATE.name, topics.STATE.qos_profile())
        recorder = start('phev_bringup', 'recorder', domain, '-p', f'out:={tmp_path / "bag"}')
        try:
            wait_until_subscribed(states)
            time.sleep(1.5)                             # seen by the recorder's publisher checks
            node.destroy_publisher(states)              # gone, not one state published
            gone = time.monotonic()
            _, err = recorder.communicate(timeout=10)
        finally:
            kill_left((recorder,))
        assert recorder.returncode == 0 and 'Traceback' not in err, err[-2000:]
        assert time.monotonic() - gone < 5.0
        assert 'went away before any of its states reached this recorder' in err, err[-2000:]
        _, topics_read, _ = read_bag(tmp_path / 'bag')     # closed: summary and metadata complete
        assert not topics_read.get('/phev/plant/state')
    finally:
        rclpy.try_shutdown(context=context)


def test_recorder_refuses_an_existing_bag_in_one_line(tmp_path):
    result = subprocess.run([executable('phev_bringup', 'recorder'), '--ros-args', '-p', f'out:={tmp_path}'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    assert f"{tmp_path}: out = '{tmp_path}': exists already" in result.stderr


COMMUTE = executable('phev_bringup', 'commute')
REPORT = executable('phev_bringup', 'report')


def start_commute(out):
    return subprocess.Popen([COMMUTE, '--scenario', str(BAGS / 'hilly_cd' / 'scenario.yaml'), '--out', str(out),
                             '--trips', '1', '--strategies', 'cdcs', '--jobs', '1', '--engine', 'ros'], text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def wait_for_recording(bag, process, size=300_000):
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        files = list(bag.glob('*.mcap')) if bag.is_dir() else []
        if files and files[0].stat().st_size > size:
            return files[0]
        time.sleep(0.2)
    process.kill()
    pytest.fail('the run did not start recording')


def worker_pids(parent):
    out = subprocess.run(['pgrep', '-P', str(parent), '-f', 'multiprocessing.spawn'], capture_output=True, text=True)
    return [int(pid) for pid in out.stdout.split()]


@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGKILL])
def test_a_stopped_or_killed_runner_leaves_closed_bags_and_no_orphans(tmp_path, signum):
    out = tmp_path / 'out'
    process = start_commute(out)
    bag = out / 'runs' / 'trip_024_cdcs'
    wait_for_recording(bag, process)
    workers = worker_pids(process.pid)
    assert workers
    os.kill(process.pid, signum)                       # to the runner only, not its process group
    output, _ = process.communicate(timeout=60)
    if signum == signal.SIGTERM:                       # said and exited as SIGTERM, not as a Ctrl-C
        assert process.returncode == 143 and 'commute: stopped by SIGTERM' in output, output[-3000:]
    deadline = time.monotonic() + 30
    while any(os.path.exists(f'/proc/{pid}') for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(os.path.exists(f'/proc/{pid}') for pid in workers), 'workers outlived the runner'
    info, topics, _ = read_bag(bag)                    # closed: summary and metadata complete
    states = topics['/phev/plant/state']
    assert len(states) > 500 and not states[-1].trip_finished
    assert info['message_count'] == sum(len(v) for v in topics.values())


def test_a_killed_writer_is_recovered_by_the_report(tmp_path):
    out = tmp_path / 'out'
    process = start_commute(out)
    bag = out / 'runs' / 'trip_024_cdcs'
    wait_for_recording(bag, process)
    for pid in worker_pids(process.pid):
        os.kill(pid, signal.SIGKILL)                   # the process that writes the bag
    process.communicate(timeout=60)
    result = subprocess.run([REPORT, str(out)], capture_output=True, text=True, timeout=120)
    assert 'Traceback' not in result.stderr
    assert 'recovered' in result.stdout and 'up to the last complete chunk' in result.stdout
    messages = BagMessages(bag)
    states = [m for m in messages if m[0] == '/phev/plant/state']
    assert messages.recovered and len(states) > 500
