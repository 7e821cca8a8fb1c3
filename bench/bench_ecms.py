"""ECMS benchmarks (issue: phev_ecms).

1. Library: one ECMS step (Eq. 19 split + engine decision) on the states of a real
   closed-loop run, median and p99 against the budget (median < 50 us). Baseline in
   the same run: the same minimisation by a dense numpy grid over the engine torque
   (200 points per step), the obvious vectorised alternative.
2. Node: state in -> command out, measured in-process from publishing a PlantState to
   receiving the answering PowertrainCommand (EventsExecutor; baseline
   SingleThreadedExecutor).
3. Full stack in lockstep over real topics: plant node + ECMS node (SoC reference),
   one process, as a multiple of real time (budget >= 100x on one core).

Usage: python bench/bench_ecms.py [--quick]   (workspace sourced)
"""

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from table import bench_main  # noqa: E402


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
        probe.create_subscription(PowertrainCommand, topics.COMMAND.name, lambda m: received.append(time.perf_counter_ns()),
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


def full_stack(duration_s):
    import rclpy
    from rclpy.parameter import Parameter

    from phev_ecms.ecms_node import EcmsNode
    from phev_planner.planner_node import PlannerNode
    from phev_core.node_support import make_executor
    from phev_plant_sim.plant_node import PlantNode

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        executor = make_executor(context)
        planner = PlannerNode(context=context, parameter_overrides=[
            Parameter('scenario', value=str(ROOT / 'bags' / 'hilly_cd' / 'scenario.yaml'))])
        executor.add_node(planner)
        ecms = EcmsNode(context=context)
        plant = PlantNode(context=context, parameter_overrides=[
            Parameter('trip_bag', value=str(ROOT / 'bags' / 'hilly_cd' / 'trip_024')),
            Parameter('initial_soc', value=0.4), Parameter('max_duration_s', value=float(duration_s))])
        executor.add_node(ecms)
        executor.add_node(plant)
        wall = plant.run_to_end(executor)
        simulated = plant.plant.k * plant.plant.config.dt
        executor.shutdown()
        for node in (planner, ecms, plant):
            node.destroy_node()
        return simulated / wall, simulated, wall
    finally:
        rclpy.shutdown(context=context)


def collect(quick=False):
    """The rows (figure, value, budget, baseline) of this benchmark."""
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.vehicle import default_vehicle_path, load_vehicle

    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    states = recorded_states(model, 120 if quick else 600)
    step = library_step(model, states)
    grid = grid_baseline(model, states)
    events = node_round_trip('events', 500 if quick else 3000)
    single = node_round_trip('single', 500 if quick else 3000)
    speed, sim, wall = full_stack(60 if quick else 300)
    rows = [
        (f'ECMS library step ({len(step)} real states)', f'median {np.median(step):.1f} us, p99 {np.percentile(step, 99):.1f} us',
         'median < 50 us', f'numpy grid of 200 points: median {np.median(grid):.0f} us'),
        ('ECMS node, state in -> command out', f'median {np.median(events):.0f} us, p99 {np.percentile(events, 99):.0f} us',
         '(100 Hz: < 10 ms)', f'SingleThreadedExecutor: median {np.median(single):.0f} us'),
        ('full stack lockstep (plant + ECMS nodes)', f'{speed:.0f}x real time ({sim:.0f} s in {wall:.1f} s)',
         '>= 100x', '-'),
    ]
    return rows



def main():
    return bench_main(__doc__, collect)


if __name__ == '__main__':
    sys.exit(main())
