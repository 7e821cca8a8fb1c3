"""ECMS benchmarks.

1. Library: one ECMS step (Eq. 19 split + engine decision) on the states of a real
   closed-loop run, median and p99 against the budget (median <= 5 us), called from
   Python (``ECMS.step``: the node's path) and inside compiled code (a compiled loop
   over the same states: the plant's compiled loop's path). Baseline in the same run:
   the same minimisation by a dense numpy grid over the engine torque (200 points per
   step), the obvious vectorised alternative.
2. Node: state in -> command out, measured in-process from publishing a PlantState to
   receiving the answering PowertrainCommand (EventsExecutor; baseline
   SingleThreadedExecutor).
3. Full stack in lockstep over real topics: planner, plant, ECMS (SoC reference) and
   recorder nodes in one process, as a multiple of real time (reported, not budgeted:
   the speed budget is the library engine's); the same without the recorder as
   the baseline.
4. The same stack as separate processes through their executables (the ROS-path
   test's setup), plant log "controller ready" to "trip finished" (reported too).
5. The same four executables in real time (the plant on its 10 ms deadlines) with a busy
   process beside them: the plant's own summary (mean period of its publish times,
   lateness behind the deadlines, overruns); baseline the same without the busy process;
   and with the ECMS of the soc_ref_detailed_preview strategy (a 30 s preview, engine every 1 s).

Usage: python bench/bench_ecms.py [--quick]   (workspace sourced)
"""

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from table import bench_main  # noqa: E402
from phev_core.processes import die_with_parent  # noqa: E402


def recorded_states(model, seconds):
    from phev_core.trip_bag import read_trip_bag
    from phev_plant_sim.plant import Plant, PlantConfig
    from phev_plant_sim.rule_controller import RuleController

    trip = read_trip_bag(ROOT / 'bags' / 'hilly_cd' / 'trip_021')
    plant = Plant(model.vehicle, trip, PlantConfig(initial_soc=0.4))
    controller = RuleController(model.vehicle)
    states = []
    while not plant.finished and len(states) < seconds * 100:
        state = plant.observe()
        states.append(state)
        plant.step(controller(state))
    return states


def library_step(model, states):
    from phev_ecms.ecms import ECMS

    ecms = ECMS(model)
    times = []
    clock = time.perf_counter_ns
    for state in states:
        start = clock()
        ecms.step(state.time_s, state.wheel_torque_demand_nm, state.motor_speed_radps, state.gear, state.soc, -4.6)
        times.append(clock() - start)
    return np.array(times) / 1000.0


def controller_steps(model, states, preview):
    """Per state, the law + split + engine decision as the node calls it (ecms_core.ecms_controller
    from Python), the SoC-reference law on the hilly_cd route model at lambda0 -4.6; with
    ``preview`` the soc_ref_detailed_preview strategy's ECMS (30 s, engine every 1 s), else the
    paper's (2 s). Returns (step times us, horizon-solve times us: preview_advantage alone, at
    every decision)."""
    from phev_comparison.run_spec import ecms_variant_settings
    from phev_ecms import ecms_core
    from phev_ecms.ecms import ECMS
    from phev_planner.scenario_route import fit_scenario_route

    _, fit = fit_scenario_route(ROOT / 'bags' / 'hilly_cd' / 'scenario.yaml')
    route = fit.model
    period, settings = ecms_variant_settings('preview' if preview else '')
    ecms = ECMS(model, decision_period_s=period, preview=settings)
    law = ecms_core.law_data(ecms_core.LAW_SOC_REFERENCE, lambda0=-4.6, reference=([0.0, 1.0], [0.3, 0.3]),
                             preview_route=(route.boundaries_m, route.boundary_speed, route.boundary_altitude))
    law_state = np.zeros(ecms_core.LAW_STATE_SLOTS)
    clock = time.perf_counter_ns
    steps, solves = [], []
    for state in states:
        args = (float(state.time_s), float(state.position_m), float('nan'), float('nan'),
                float(state.wheel_torque_demand_nm), float(state.motor_speed_radps), int(state.gear), float(state.soc))
        due = state.time_s >= ecms.state[ecms_core.E_NEXT_DECISION]
        start = clock()
        ecms_core.ecms_controller(ecms.state, ecms.data, law_state, law, *args)
        steps.append(clock() - start)
        if preview and due:
            start = clock()
            ecms_core.preview_advantage(ecms.data, law, float(state.position_m), float(state.motor_speed_radps),
                                        int(state.gear), float(state.soc), -4.6, float(state.wheel_torque_demand_nm))
            solves.append(clock() - start)
    return np.array(steps) / 1000.0, np.array(solves) / 1000.0


def compiled_step(model, states):
    """Median cost of one ECMS step inside compiled code: a compiled loop over the states,
    timed per step with numba's clock-free approach (the whole loop, repeated; the
    median of the per-repeat means)."""
    from numba import njit

    from phev_ecms import ecms_core
    from phev_ecms.ecms import ECMS

    columns = np.array([(s.time_s, s.wheel_torque_demand_nm, s.motor_speed_radps, s.gear, s.soc) for s in states])

    @njit(cache=False)
    def loop(state, data, columns):
        total = 0.0
        for row in range(columns.shape[0]):
            on, engine, motor = ecms_core.ecms_step(state, data, columns[row, 0], columns[row, 1], columns[row, 2],
                                                    int(columns[row, 3]), columns[row, 4], -4.6)
            total += engine + motor
        return total

    ecms = ECMS(model)
    loop(ecms.state.copy(), ecms.data, columns[:10])
    means = []
    for _ in range(7):
        start = time.perf_counter_ns()
        loop(ecms.state.copy(), ecms.data, columns)
        means.append((time.perf_counter_ns() - start) / len(states) / 1000.0)
    return float(np.median(means)), float(min(means)), float(max(means))


def grid_baseline(model, states, points=200):
    from phev_core.quasi_static import FUEL_PRICE_EUR_PER_KG

    v = model.vehicle
    times = []
    for state in states[::10]:
        start = time.perf_counter_ns()
        gear = state.gear
        ratio = v.gear_ratios[gear - 1]
        gain = ratio * v.gear_efficiencies[gear - 1]
        w = max(state.motor_speed_radps * ratio, v.engine_idle_speed)
        engine = np.linspace(0.0, float(model.engine_max_torque(w)), points)
        demand = state.wheel_torque_demand_nm
        eta = v.final_drive_efficiency if demand >= 0 else 1 / v.final_drive_efficiency
        motor = demand / (eta * v.final_drive_ratio) - gain * engine
        current = model.cell_current(model.battery_power(model.motor_power(state.motor_speed_radps, motor)), state.soc)
        cost = FUEL_PRICE_EUR_PER_KG * 0.01 * model.fuel_rate(w, engine) + 4.6 * 0.01 * current / v.cell_capacity_c
        int(np.nanargmin(np.where(np.isfinite(cost), cost, np.nan))) if np.isfinite(cost).any() else 0
        times.append(time.perf_counter_ns() - start)
    return np.array(times) / 1000.0


def node_round_trip(executor_kind, samples=2000):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor

    from phev_core import topics
    from phev_ecms.ecms_node import EcmsNode
    from phev_msgs.msg import PlantState, PowertrainCommand

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        ecms = EcmsNode(context=context, parameter_overrides=[rclpy.parameter.Parameter('strategy', value='cdcs')])
        probe = rclpy.create_node('probe', context=context)
        publisher = probe.create_publisher(PlantState, topics.STATE.name, topics.STATE.qos_profile())
        received = []
        probe.create_subscription(PowertrainCommand, topics.COMMAND.name,
                                  lambda m: received.append(time.perf_counter_ns()),
                                  topics.COMMAND.qos_profile())
        executor = (EventsExecutor if executor_kind == 'events' else SingleThreadedExecutor)(context=context)
        executor.add_node(ecms)
        executor.add_node(probe)
        while publisher.get_subscription_count() == 0 or ecms.count_publishers(topics.COMMAND.name) == 0 \
                or probe.count_publishers(topics.COMMAND.name) == 0:
            executor.spin_once(timeout_sec=0.05)
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
        latencies = []
        msg = PlantState(soc=0.5, speed_mps=15.0, gear=4, motor_speed_radps=220.0, wheel_torque_demand_nm=400.0)
        for k in range(samples):
            msg.step = k
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 10_000_000, 1_000_000_000)
            count = len(received)
            start = time.perf_counter_ns()
            publisher.publish(msg)
            while len(received) == count:
                executor.spin_once(timeout_sec=1.0)
            latencies.append(received[-1] - start)
        executor.shutdown()
        ecms.destroy_node()
        probe.destroy_node()
        return np.array(latencies) / 1000.0
    finally:
        rclpy.shutdown(context=context)


def full_stack(duration_s, record):
    import tempfile

    import rclpy
    from rclpy.parameter import Parameter

    from phev_comparison.recorder import RecorderNode
    from phev_ecms.ecms_node import EcmsNode
    from phev_planner.planner_node import PlannerNode
    from phev_core.node_support import make_executor
    from phev_plant_sim.plant_node import PlantNode

    context = rclpy.Context()
    rclpy.init(context=context)
    nodes = []
    try:
        executor = make_executor(context)
        if record:
            out = Path(tempfile.mkdtemp()) / 'bench_run'
            nodes.append(RecorderNode(context=context, parameter_overrides=[
                Parameter('out', value=str(out)), Parameter('stop_on_trip_finished', value=False),
                Parameter('use_sim_time', value=True)]))
        nodes.append(PlannerNode(context=context, parameter_overrides=[
            Parameter('scenario', value=str(ROOT / 'bags' / 'hilly_cd' / 'scenario.yaml'))]))
        nodes.append(EcmsNode(context=context, parameter_overrides=[
            Parameter('command_subscribers', value=2 if record else 1)]))
        plant = PlantNode(context=context, parameter_overrides=[
            Parameter('trip_bag', value=str(ROOT / 'bags' / 'hilly_cd' / 'trip_024')),
            Parameter('initial_soc', value=0.4), Parameter('max_duration_s', value=float(duration_s)),
            Parameter('state_subscribers', value=2 if record else 1)])
        nodes.append(plant)
        for node in nodes:
            executor.add_node(node)
        wall = plant.run_to_end(executor)
        simulated = plant.plant.k * plant.plant.config.dt
        executor.shutdown()
        return simulated / wall, simulated, wall
    finally:
        for node in nodes:
            if isinstance(node, RecorderNode):
                node.close()
            node.destroy_node()
        rclpy.shutdown(context=context)


def two_process_round_trip(domain=232, rounds=5000):
    """The bare messaging floor of separate processes (bench/pingpong.py), in us."""
    import os
    import subprocess

    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    script = str(Path(__file__).resolve().parent / 'pingpong.py')
    pong = subprocess.Popen([sys.executable, script, 'pong'], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, preexec_fn=die_with_parent)
    try:
        out = subprocess.run([sys.executable, script, 'ping', str(rounds)], env=env, capture_output=True, text=True,
                             timeout=300, check=True).stdout
        return float(out.strip().splitlines()[-1])
    finally:
        pong.terminate()
        pong.wait(timeout=10)


def separate_processes(duration_s, domain=231, mode='lockstep', busy=False, ecms_parameters=()):
    """Planner, ECMS, plant and recorder as four processes (their executables); ``mode``
    the plant's; ``busy``: a fifth process spins on a core meanwhile; ``ecms_parameters``:
    'name:=value' items for the ECMS node. Returns (speed-up, simulated s, wall s, the
    plant's realtime summary line or '')."""
    import os
    import re
    import subprocess
    import sys
    import tempfile

    from ament_index_python.packages import get_package_prefix

    def start(package, name, *parameters):
        env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
        arguments = [item for parameter in parameters for item in ('-p', parameter)]
        return subprocess.Popen([str(Path(get_package_prefix(package)) / 'lib' / package / name), '--ros-args',
                                 *arguments], env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                preexec_fn=die_with_parent)

    out = Path(tempfile.mkdtemp()) / 'bench_run'
    sim_time = f"use_sim_time:={'true' if mode == 'lockstep' else 'false'}"
    processes = [start('phev_bringup', 'recorder', f'out:={out}', sim_time),
                 start('phev_planner', 'planner_node', f"scenario:={ROOT / 'bags' / 'hilly_cd' / 'scenario.yaml'}",
                       sim_time),
                 start('phev_ecms', 'ecms_node', sim_time, 'command_subscribers:=2', *ecms_parameters)]
    if busy:
        processes.append(subprocess.Popen([sys.executable, '-c', 'while True: pass'], preexec_fn=die_with_parent))
    plant = start('phev_plant_sim', 'plant_node', f"trip_bag:={ROOT / 'bags' / 'hilly_cd' / 'trip_024'}",
                  'initial_soc:=0.4', f'max_duration_s:={float(duration_s)}', 'state_subscribers:=2', f'mode:={mode}')
    try:
        _, log = plant.communicate(timeout=600)
        stamps, summary = {}, ''
        for line in log.splitlines():
            found = re.match(r'\[INFO\] \[(\d+\.\d+)\] \[plant\]: (controller ready|trip finished)', line)
            if found:
                stamps[found.group(2)] = float(found.group(1))
            if '[plant]: realtime:' in line:
                summary = line.split('[plant]: realtime: ', 1)[1]
        if len(stamps) < 2:
            raise RuntimeError(f"the plant did not finish the trip: {log[-2000:]}")
        wall = stamps["trip finished"] - stamps["controller ready"]
        return duration_s / wall, duration_s, wall, summary
    finally:
        for process in processes + [plant]:
            if process.poll() is None:
                process.terminate()
        for process in processes + [plant]:
            try:
                process.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()


def collect(quick=False):
    """The rows (figure, value, budget, baseline) of this benchmark."""
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.vehicle import default_vehicle_path, load_vehicle

    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    states = recorded_states(model, 120 if quick else 600)
    step = library_step(model, states)
    inside, inside_low, inside_high = compiled_step(model, states)
    grid = grid_baseline(model, states)
    preview_steps, solves = controller_steps(model, states, preview=True)
    paper_steps, _ = controller_steps(model, states, preview=False)
    events = node_round_trip('events', 500 if quick else 3000)
    single = node_round_trip('single', 500 if quick else 3000)
    duration = 60 if quick else 300
    recorded, sim, wall = full_stack(duration, record=True)
    bare, *_ = full_stack(duration, record=False)
    apart, apart_sim, apart_wall, _ = separate_processes(duration)
    realtime_s = 20 if quick else 60
    *_, realtime_busy = separate_processes(realtime_s, domain=228, mode='realtime', busy=True)
    *_, realtime_idle = separate_processes(realtime_s, domain=229, mode='realtime')
    from phev_comparison.strategies import CONTROLLERS

    preview = [f'{name}:={value}' for name, value in CONTROLLERS['preview']]
    *_, realtime_preview = separate_processes(realtime_s, domain=227, mode='realtime', busy=True,
                                              ecms_parameters=preview)
    floor = two_process_round_trip()
    rows = [
        (f'ECMS library step ({len(step)} real states), from Python',
         f'median {np.median(step):.1f} us, p99 {np.percentile(step, 99):.1f} us', 'median <= 5 us',
         f'numpy grid of 200 points: median {np.median(grid):.0f} us'),
        ('the same inside compiled code (mean per step)',
         f'{inside:.2f} us (7 repeats: {inside_low:.2f}-{inside_high:.2f})',
         'median <= 5 us', '-'),
        (f'ECMS with a 30 s preview, law + split + engine decision from Python ({len(preview_steps)} states)',
         f'median {np.median(preview_steps):.1f} us, p99 {np.percentile(preview_steps, 99):.1f} us, '
         f'max {preview_steps.max():.0f} us', 'median < 20 us, p99 < 1 ms',
         f'the paper\'s ECMS the same way: median {np.median(paper_steps):.1f} us, '
         f'p99 {np.percentile(paper_steps, 99):.1f} us'),
        (f"the preview's horizon solve (30 stages, {len(solves)} decisions)",
         f'median {np.median(solves):.0f} us, p99 {np.percentile(solves, 99):.0f} us', '< 5 ms', '-'),
        ('ECMS node, state in -> command out',
         f'median {np.median(events):.0f} us, p99 {np.percentile(events, 99):.0f} us',
         '(100 Hz: < 10 ms)', f'SingleThreadedExecutor: median {np.median(single):.0f} us'),
        ('full stack lockstep, one process (plant + ECMS + recorder)', f'{recorded:.0f}x real time ({sim:.0f} s in '
         f'{wall:.1f} s)', 'reported (no budget)', f'without the recorder: {bare:.0f}x'),
        ('full stack lockstep, separate processes', f'{apart:.0f}x real time ({apart_sim:.0f} s in {apart_wall:.1f} s)',
         'reported (no budget)', f'bare two-process round trip {floor:.0f} us = {10000 / floor:.0f}x'),
        (f'realtime, 4 executables, {realtime_s} s of trip, a busy process beside', realtime_busy,
         'mean period within 0.1 % of 10 ms, p99 lateness < 2 ms, 0 skipped', f'no busy process: {realtime_idle}'),
        (f'the same with the ECMS deciding over a 30 s preview ({", ".join(preview)})', realtime_preview,
         'mean period within 0.1 % of 10 ms, p99 lateness < 2 ms, 0 skipped', 'the row above'),
    ]
    return rows



def main():
    return bench_main(__doc__, collect)


if __name__ == '__main__':
    sys.exit(main())
