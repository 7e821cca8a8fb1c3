"""Plans: what the server ships to the car (a SoC reference or a cost-to-go), with the
route model they were computed on, as phev_msgs/DischargePlan and as an MCAP bag.

``compute_plan`` runs one method on a route model: 'detailed' or 'simplified' (Approach
A, the convex programs with the threshold iteration) or 'dp' (Approach B).
"""

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from phev_core.bag_types import qos, typestore
from phev_core.errors import InputError
from phev_planner.convex import ConvexPlanner
from phev_planner.dp import DPProblem
from phev_planner.route_model import RouteModel

PLAN_TOPIC = '/phev/plan'
PLAN_TYPE = 'phev_msgs/msg/DischargePlan'
METHODS = {'detailed': 0, 'simplified': 1, 'dp': 2}     # DischargePlan.METHOD_* constants
METHOD_NAMES = {value: name for name, value in METHODS.items()}


@dataclass
class Plan:
    route_id: str
    method: str
    route: RouteModel
    initial_soc: float
    final_soc: float
    soc_reference: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lambda0: float = 0.0
    soc_grid: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    cost_to_go: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    predicted_fuel_kg: float = 0.0
    predicted_cost_eur: float = 0.0
    solver: str = ''
    status: str = ''
    solve_time_s: float = 0.0
    stamp_ns: int = 0
    log: list = field(default_factory=list)

    def fields(self):
        """DischargePlan fields (without the header) as plain values and arrays."""
        route = self.route
        values = dict(
            route_id=self.route_id, method=METHODS[self.method],
            segment_boundaries_m=np.asarray(route.boundaries_m, float),
            boundary_altitude_m=np.asarray(route.boundary_altitude, float),
            boundary_speed_mps=np.asarray(route.boundary_speed, float),
            segment_speed_mps=np.asarray(route.speed, float), segment_grade_rad=np.asarray(route.grade, float),
            segment_time_s=np.asarray(route.travel_time, float),
            initial_soc=float(self.initial_soc), final_soc=float(self.final_soc),
            soc_reference=np.asarray(self.soc_reference, float), lambda0=float(self.lambda0),
            soc_grid=np.asarray(self.soc_grid, np.float32), cost_to_go=np.asarray(self.cost_to_go, np.float32).ravel(),
            predicted_fuel_kg=float(self.predicted_fuel_kg), predicted_cost_eur=float(self.predicted_cost_eur),
            solver=self.solver, status=self.status, solve_time_s=float(self.solve_time_s))
        return {name: np.ascontiguousarray(value) if isinstance(value, np.ndarray) else value
                for name, value in values.items()}

    def to_msg(self, msg_class):
        """An rclpy phev_msgs.msg.DischargePlan (pass the class: this module has no rclpy)."""
        msg = msg_class()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(self.stamp_ns), 1_000_000_000)
        msg.header.frame_id = 'route'
        for name, value in self.fields().items():
            setattr(msg, name, value.tolist() if isinstance(value, np.ndarray) and value.dtype == float else value)
        return msg

    def serialize(self):
        """CDR bytes of the DischargePlan message (what goes over the wire and into bags)."""
        store = typestore()
        types = store.types
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=int(self.stamp_ns) // 1_000_000_000,
                                                        nanosec=int(self.stamp_ns) % 1_000_000_000),
            frame_id='route')
        return bytes(store.serialize_cdr(types[PLAN_TYPE](header=header, **self.fields()), PLAN_TYPE))

    @property
    def size_bytes(self):
        return len(self.serialize())

    def save(self, path, force=False):
        """Write the plan as a rosbag2 MCAP directory with one message on /phev/plan."""
        from rosbags.rosbag2 import StoragePlugin, Writer

        path = Path(path)
        if path.exists():
            if not force:
                raise InputError(path, 'output', str(path), 'exists already; use --force to replace it')
            import shutil
            shutil.rmtree(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        store = typestore()
        with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            writer.set_custom_data('phev.plan_method', self.method)
            writer.set_custom_data('phev.route_id', self.route_id)
            connection = writer.add_connection(PLAN_TOPIC, PLAN_TYPE, typestore=store,
                                               offered_qos_profiles=[qos(transient_local=True, depth=1)])
            writer.write(connection, max(int(self.stamp_ns), 1), self.serialize())
        return path


def plan_from_msg(msg):
    """A Plan from a DischargePlan message (rclpy or rosbags)."""
    arrays = lambda name: np.asarray(getattr(msg, name), dtype=float)
    boundaries = arrays('segment_boundaries_m')
    grid = np.asarray(msg.soc_grid, dtype=np.float32)
    cost = np.asarray(msg.cost_to_go, dtype=np.float32)
    if grid.size:
        rows = cost.size // grid.size
        if rows * grid.size != cost.size or rows != len(boundaries):
            raise InputError('plan', 'cost_to_go', cost.size,
                             f"expected {len(boundaries)} x {grid.size} values for the route and SoC grid")
        cost = cost.reshape(rows, grid.size)
    else:
        cost = np.zeros((0, 0), np.float32)
    method = METHOD_NAMES.get(int(msg.method))
    if method is None:
        raise InputError('plan', 'method', int(msg.method), f"unknown method; expected one of {sorted(METHOD_NAMES)}")
    route = RouteModel(msg.route_id, boundaries, arrays('boundary_speed_mps'), arrays('boundary_altitude_m'))
    return Plan(route_id=msg.route_id, method=method, route=route, initial_soc=msg.initial_soc,
                final_soc=msg.final_soc, soc_reference=arrays('soc_reference'), lambda0=msg.lambda0, soc_grid=grid,
                cost_to_go=cost, predicted_fuel_kg=msg.predicted_fuel_kg, predicted_cost_eur=msg.predicted_cost_eur,
                solver=msg.solver, status=msg.status, solve_time_s=msg.solve_time_s,
                stamp_ns=msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)


def load_plan(path):
    """Read the (last) plan of a plan bag written by ``Plan.save`` or recorded from /phev/plan."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    path = Path(path)
    if not path.exists():
        raise InputError(path, 'plan', str(path), 'does not exist')
    store = typestore()
    try:
        with Reader(path) as reader:
            connections = [c for c in reader.connections if c.topic == PLAN_TOPIC]
            if not connections:
                raise InputError(path, PLAN_TOPIC, sorted(c.topic for c in reader.connections), 'topic missing')
            messages = [raw for _, _, raw in reader.messages(connections=connections)]
    except InputError:
        raise
    except (ReaderError, OSError, ValueError, KeyError) as error:
        raise InputError(path, 'plan', str(path), f"not a readable plan bag ({type(error).__name__}: {error})") from None
    if not messages:
        raise InputError(path, PLAN_TOPIC, 0, 'no plan message')
    return plan_from_msg(store.deserialize_cdr(messages[-1], PLAN_TYPE))


def compute_plan(model, route, initial_soc, final_soc, method, soc_points=400, log=None, start_position_m=0.0):
    """Plan ``method`` on ``route`` (from ``start_position_m``, for re-planning) and SoC window."""
    if method not in METHODS:
        raise InputError('plan request', 'method', method, f"expected one of {sorted(METHODS)}")
    remaining = route.remaining(start_position_m) if start_position_m > 0 else route
    log = log or (lambda text: None)
    solve_log = []
    started = time.perf_counter()
    if method == 'dp':
        log(f"dp: {remaining.segments} segments x {soc_points} SoC points")
        problem = DPProblem(model, remaining, initial_soc, final_soc, soc_points=soc_points)
        _log_clipped(problem.inputs, log)
        try:
            solution = problem.solve()
        except ValueError as error:
            raise InputError('plan request', 'initial_soc', initial_soc, f"dp: {error}") from None
        plan = Plan(route.route_id, method, remaining, initial_soc, final_soc, soc_reference=solution.soc,
                    lambda0=float(np.interp(initial_soc, solution.soc_grid, np.gradient(
                        solution.cost_to_go[0].astype(float), solution.soc_grid.astype(float)))),
                    soc_grid=solution.soc_grid, cost_to_go=solution.cost_to_go,
                    predicted_fuel_kg=solution.fuel_kg, predicted_cost_eur=solution.cost_eur,
                    solver=f'numpy dp, {solution.controls_per_stage} controls per stage', status='optimal',
                    solve_time_s=solution.solve_time_s)
    else:
        planner = ConvexPlanner(model, remaining, initial_soc, final_soc, method)
        _log_clipped(planner.inputs, log)
        solution = planner.optimise_threshold(log=lambda text: (log(text), solve_log.append(text)))
        plan = Plan(route.route_id, method, remaining, initial_soc, final_soc, soc_reference=solution.soc,
                    lambda0=solution.lambda0, predicted_fuel_kg=solution.fuel_kg,
                    predicted_cost_eur=solution.cost_eur, solver='cvxpy/Clarabel', status=solution.status,
                    solve_time_s=solution.solve_time_s)
        plan.log = solve_log
        if solution.status != 'optimal':
            log(f"{method}: solver status {solution.status} (reported in the plan)")
    log(f"{method}: cost {plan.predicted_cost_eur:.4f} EUR, fuel {plan.predicted_fuel_kg:.3f} kg, "
        f"{time.perf_counter() - started:.2f} s")
    return plan



def _log_clipped(inputs, log):
    for k in inputs.clipped:
        log(f"segment {k} at {inputs.positions_m[k]:.0f} m: demand clipped to the powertrain's capability")
