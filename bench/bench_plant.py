"""Plant benchmarks (issue: the vehicle and the forward plant).

1. Library simulation speed as a multiple of real time on one core, whole real trips,
   rule controller (budget >= 2000x). Baseline in the same run: the same plant with its
   map look-ups done by numpy calls per step (np.interp) instead of plain-float bisection,
   the variant the "plain floats at 100 Hz" rule avoids.
2. plant_node in lockstep against a minimal responder node (answers each state with a
   zero-torque command), as a multiple of real time (budget: enough to keep the full
   stack >= 100x, so the plant alone needs well above 100x). Baseline: the same with
   rclpy's SingleThreadedExecutor instead of the EventsExecutor.

Usage: python bench/bench_plant.py [--quick]   (workspace sourced)
"""

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from table import bench_main  # noqa: E402


def library_speed(trips, use_numpy_lookups=False):
    from phev_core import components
    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_plant_sim.plant import PlantConfig, simulate
    from phev_plant_sim.rule_controller import RuleController

    saved = components.Table1D.__call__, components.Table2D.__call__
    if use_numpy_lookups:
        components.Table1D.__call__ = lambda self, x: float(np.interp(x, self.x_array, self.y_array))
        components.Table2D.__call__ = lambda self, u, v: float(self.many(u, v))
    try:
        vehicle = load_vehicle(default_vehicle_path())
        simulated, wall, errors = 0.0, 0.0, []
        for bag in trips:
            trip = read_trip_bag(bag)
            controller = RuleController(vehicle)
            start = time.perf_counter()
            result = simulate(vehicle, trip, controller, PlantConfig(initial_soc=0.6))
            wall += time.perf_counter() - start
            simulated += result.duration_s
            errors.append((result.speed_rms_error_mps * 3.6, bag.name))
        return simulated / wall, simulated, wall, max(errors)
    finally:
        components.Table1D.__call__, components.Table2D.__call__ = saved


def node_speed(bag, duration_s, executor_kind):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from phev_msgs.msg import PlantState, PowertrainCommand
    from phev_core import topics
    from phev_plant_sim.plant_node import PlantNode

    class Responder(Node):
        def __init__(self, context):
            super().__init__('responder', context=context)
            self.pub = self.create_publisher(PowertrainCommand, topics.COMMAND.name, topics.COMMAND.qos_profile())
            self.create_subscription(PlantState, topics.STATE.name, self.answer, topics.STATE.qos_profile())
            self.command = PowertrainCommand()

        def answer(self, msg):
            self.command.header = msg.header
            self.command.step = msg.step
            self.pub.publish(self.command)

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        plant = PlantNode(context=context, parameter_overrides=[
            Parameter('trip_bag', value=str(bag)), Parameter('max_duration_s', value=float(duration_s)),
            Parameter('initial_soc', value=0.6)])
        responder = Responder(context)
        executor = (EventsExecutor if executor_kind == 'events' else SingleThreadedExecutor)(context=context)
        executor.add_node(plant)
        executor.add_node(responder)
        wall = plant.run_to_end(executor)
        simulated = plant.plant.k * plant.plant.config.dt
        executor.shutdown()
        plant.destroy_node()
        responder.destroy_node()
        return simulated / wall, simulated, wall
    finally:
        rclpy.shutdown(context=context)


def collect(quick=False):
    """The rows (figure, value, budget, baseline) of this benchmark."""
    trips = sorted((ROOT / 'bags').glob('*/trip_*'))
    if quick:
        trips = [ROOT / 'bags' / 'hilly_cd' / 'trip_021']
    rows = []
    speed, sim, wall, (worst, worst_trip) = library_speed(trips)
    base, *_ = library_speed(trips[:1], use_numpy_lookups=True)
    rows.append((f'plant library, rule controller, {len(trips)} real trips',
                 f'{speed:.0f}x real time ({sim:.0f} s in {wall:.1f} s)', '>= 2000x', f'numpy look-ups: {base:.0f}x'))
    rows.append(('driver speed RMS error, worst whole trip', f'{worst:.2f} km/h ({worst_trip})', '< 1 km/h', '-'))
    duration = 60.0 if quick else 300.0
    bag = ROOT / 'bags' / 'hilly_cd' / 'trip_021'
    events, sim, wall = node_speed(bag, duration, 'events')
    single, _, _ = node_speed(bag, duration, 'single')
    rows.append(('plant_node lockstep + responder, EventsExecutor', f'{events:.0f}x real time ({sim:.0f} s in {wall:.1f} s)',
                 '>> 100x (full stack >= 100x)', f'SingleThreadedExecutor: {single:.0f}x'))
    return rows



def main():
    return bench_main(__doc__, collect)


if __name__ == '__main__':
    sys.exit(main())
