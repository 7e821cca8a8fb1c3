"""Plant benchmarks: the vehicle and the forward plant, the compiled core.

1. Library simulation speed as a multiple of real time, whole real trips, rule
   controller (budget >= 5000x on one core): the compiled loop (plant_core.run_loop)
   on one core, and simulate_many on every core. Baseline in the same run: the same
   plant and controller stepped from Python (one compiled plant step and one compiled
   controller call per 10 ms step, the path of a controller without ``compiled()``).
2. plant_node in lockstep against a minimal responder node (answers each state with a
   zero-torque command), as a multiple of real time. Baseline: the same with rclpy's
   SingleThreadedExecutor instead of the EventsExecutor.

Usage: python bench/bench_plant.py [--quick]   (workspace sourced)
"""

import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from table import bench_main  # noqa: E402


class StepByStep:
    """The controller without ``compiled()``: simulate() drives it from Python."""

    def __init__(self, controller):
        self.controller = controller

    def __call__(self, state):
        return self.controller(state)


def library_speed(trips, how='compiled'):
    """(x real time, simulated s, wall s, worst speed RMS error) of the trips, ``how``:
    'compiled' (one core), 'many' (simulate_many on every core) or 'python' (stepped)."""
    import os

    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_plant_sim.plant import PlantConfig, simulate, simulate_many
    from phev_plant_sim.rule_controller import RuleController

    vehicle = load_vehicle(default_vehicle_path())
    loaded = [read_trip_bag(bag) for bag in trips]
    config = PlantConfig(initial_soc=0.6)
    simulate(vehicle, loaded[0], RuleController(vehicle), config)          # loads the compiled core
    controllers = [RuleController(vehicle) for _ in loaded]
    if how == 'python':
        controllers = [StepByStep(controller) for controller in controllers]
    start = time.perf_counter()
    if how == 'many':
        results = simulate_many(vehicle, loaded, controllers, config, workers=os.cpu_count())
    else:
        results = [simulate(vehicle, trip, controller, config) for trip, controller in zip(loaded, controllers)]
    wall = time.perf_counter() - start
    simulated = sum(result.duration_s for result in results)
    worst = max((result.speed_rms_error_mps * 3.6, bag.name) for result, bag in zip(results, trips))
    return simulated / wall, simulated, wall, worst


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
    many, many_sim, many_wall, _ = library_speed(trips, 'many')
    stepped, *_ = library_speed(trips[:1], 'python')
    rows.append((f'plant library, rule controller, {len(trips)} real trips, one core',
                 f'{speed:.0f}x real time ({sim:.0f} s in {wall:.2f} s)', '>= 5000x',
                 f'stepped from Python: {stepped:.0f}x'))
    rows.append((f'the same with simulate_many on {os.cpu_count()} cores',
                 f'{many:.0f}x real time ({many_sim:.0f} s in '
                 f'{many_wall:.2f} s)', '-', f'one core: {speed:.0f}x'))
    rows.append(('driver speed RMS error, worst whole trip', f'{worst:.2f} km/h ({worst_trip})', '< 1 km/h', '-'))
    duration = 60.0 if quick else 300.0
    bag = ROOT / 'bags' / 'hilly_cd' / 'trip_021'
    events, sim, wall = node_speed(bag, duration, 'events')
    single, _, _ = node_speed(bag, duration, 'single')
    rows.append(('plant_node lockstep + responder, EventsExecutor',
                 f'{events:.0f}x real time ({sim:.0f} s in {wall:.1f} s)',
                 'reported (no budget)', f'SingleThreadedExecutor: {single:.0f}x'))
    return rows



def main():
    return bench_main(__doc__, collect)


if __name__ == '__main__':
    sys.exit(main())
