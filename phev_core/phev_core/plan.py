"""Plans: what the server ships to the car (a SoC reference, Sec. 3.1, or a cost-to-go,
Sec. 3.2), with the route model they were computed on, as phev_msgs/DischargePlan and as
a one-message MCAP plan bag.

This is the contract between the planner (which computes plans) and the ECMS (which
follows them): neither imports the other. ``validate_plan`` is the one check every plan
passes at a boundary (a message from the network, a bag from disk), so that a malformed
plan is refused with its reason instead of failing later inside a 100 Hz callback.
"""

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from phev_core.errors import InputError
from phev_core.route_model import RouteModel
from phev_core.topics import PLAN


@dataclass(frozen=True)
class PlanMethod:
    """A planner method as the plan message names it."""

    name: str
    msg_id: int            # the value of DischargePlan.<msg_constant>
    msg_constant: str
    cost_to_go: bool       # the plan carries J(z, x) on a SoC grid (else only a SoC reference)


# The methods a plan can come from; phev_planner.methods registers how each is computed.
PLAN_METHODS = {m.name: m for m in (
    PlanMethod('detailed', 0, 'METHOD_CONVEX_DETAILED', cost_to_go=False),       # SOCP, Eqs. 14-15
    PlanMethod('simplified', 1, 'METHOD_CONVEX_SIMPLIFIED', cost_to_go=False),   # QCLP, Eq. 16
    PlanMethod('dp', 2, 'METHOD_DYNAMIC_PROGRAMMING', cost_to_go=True),          # DP, Eq. 17
    PlanMethod('dp_expected', 3, 'METHOD_DP_EXPECTED', cost_to_go=True),        # DP over the trips' demands, Sec. 6
)}
METHOD_BY_ID = {m.msg_id: m.name for m in PLAN_METHODS.values()}
# How far a SoC reference may sit outside the vehicle's SoC window (DP grids extend 0.02 beyond it)
SOC_WINDOW_TOLERANCE = 0.03


@dataclass(frozen=True)
class PlanCalibration:
    """A plan's closed-loop calibration on the training trips (phev_comparison.calibration):
    the price scale and landing gains the *_calibrated laws use, and what they did on the
    training trips (means, fuel at x_f) against the paper's law on the same plan."""

    trips: int
    price_scale: float
    kp: float                     # EUR per unit SoC per unit SoC error, at the start
    landing_min_m: float
    fuel_before_kg: float
    fuel_after_kg: float
    final_soc_before: float
    final_soc_after: float
    soc_reference: tuple = ()     # N+1 SoCs the calibrated laws pull to; () = the plan's soc_reference

    FIELDS = ('trips', 'price_scale', 'kp', 'landing_min_m', 'fuel_before_kg', 'fuel_after_kg', 'final_soc_before',
              'final_soc_after')

    def reference(self, plan):
        """The SoC reference the calibrated laws pull to on ``plan``."""
        return np.asarray(self.soc_reference or plan.soc_reference, float)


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
    calibration: PlanCalibration = None

    def fields(self):
        """DischargePlan fields (without the header) as plain values and arrays."""
        route = self.route
        values = dict(
            route_id=self.route_id, method=PLAN_METHODS[self.method].msg_id,
            segment_boundaries_m=np.asarray(route.boundaries_m, float),
            boundary_altitude_m=np.asarray(route.boundary_altitude, float),
            boundary_speed_mps=np.asarray(route.boundary_speed, float),
            segment_speed_mps=np.asarray(route.speed, float), segment_grade_rad=np.asarray(route.grade, float),
            segment_time_s=np.asarray(route.travel_time, float),
            geometry_points=len(route.boundaries_m) if route.has_geometry else 0,
            boundary_lat_lon_deg=(np.column_stack((route.boundary_latitude, route.boundary_longitude)).ravel()
                                  if route.has_geometry else np.zeros(0)),
            initial_soc=float(self.initial_soc), final_soc=float(self.final_soc),
            soc_reference=np.asarray(self.soc_reference, float), lambda0=float(self.lambda0),
            soc_grid=np.asarray(self.soc_grid, np.float32), cost_to_go=np.asarray(self.cost_to_go, np.float32).ravel(),
            predicted_fuel_kg=float(self.predicted_fuel_kg), predicted_cost_eur=float(self.predicted_cost_eur),
            solver=self.solver, status=self.status, solve_time_s=float(self.solve_time_s))
        calibration = self.calibration
        for name in PlanCalibration.FIELDS:
            value = 0 if calibration is None else getattr(calibration, name)
            values[f'calibration_{name}'] = int(value) if name == 'trips' else float(value)
        values['calibration_soc_reference'] = np.asarray(() if calibration is None else calibration.soc_reference,
                                                         np.float32)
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
        from phev_core.bag_types import typestore

        store = typestore()
        types = store.types
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=int(self.stamp_ns) // 1_000_000_000,
                                                        nanosec=int(self.stamp_ns) % 1_000_000_000),
            frame_id='route')
        return bytes(store.serialize_cdr(types[PLAN.type](header=header, **self.fields()), PLAN.type))

    @property
    def size_bytes(self):
        return len(self.serialize())

    def save(self, path, force=False):
        """Write the plan as a rosbag2 MCAP directory with one message on /phev/plan, logged
        at the plan's stamp."""
        from phev_core.bag_writer import BagWriter

        from phev_core.output import ReplacedOutput

        path = Path(path)
        from phev_core.topics import TIME_BASE_KEY, TIME_BASE_SIM, TIME_BASE_WALL

        # stamped when planned (wall clock); a plan stamped 0 is one a run bag carries at sim time 0
        custom = {'phev.plan_method': self.method, 'phev.route_id': self.route_id,
                  TIME_BASE_KEY: TIME_BASE_WALL if self.stamp_ns else TIME_BASE_SIM}
        with ReplacedOutput(path, force, 'bag'):
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                with BagWriter(path, {PLAN.absolute: (PLAN.type, PLAN.bag_qos())}, custom,
                               library='phev_core plan') as writer:
                    writer.write(PLAN.absolute, self.serialize(), int(self.stamp_ns))
            except OSError as error:
                raise InputError(path, 'output', str(path), f"cannot be written: {error.strerror or error}") from None
        return path


def _problem(name, value, text):
    raise InputError('plan', name, value, text)


def _finite(name, values):
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        _problem(name, float(values[bad[0]]), f"not finite (element {int(bad[0])} of {values.size})")


def validate_plan(plan, soc_window=None):
    """Refuse a plan the ECMS could not follow: array lengths against the route, finite
    values, increasing boundaries and SoC grid, SoC values within [0, 1] (and within
    ``soc_window`` = (soc_min, soc_max) +- SOC_WINDOW_TOLERANCE when given). Raises
    InputError naming the field and value; returns the plan."""
    route = plan.route
    boundaries = np.asarray(route.boundaries_m, float)
    n = len(boundaries) - 1
    if n < 1:
        _problem('segment_boundaries_m', len(boundaries), 'a route needs at least 2 boundaries')
    _finite('segment_boundaries_m', boundaries)
    if np.any(np.diff(boundaries) <= 0.0):
        k = int(np.flatnonzero(np.diff(boundaries) <= 0.0)[0])
        _problem('segment_boundaries_m', float(boundaries[k + 1]),
                 f"not increasing after {boundaries[k]:g} m (index {k + 1})")
    for name, values in (('boundary_speed_mps', route.boundary_speed),
                         ('boundary_altitude_m', route.boundary_altitude)):
        values = np.asarray(values, float)
        if len(values) != n + 1:
            _problem(name, len(values), f"expected {n + 1} values, one per segment boundary")
        _finite(name, values)
    if route.boundary_latitude is not None and len(route.boundary_latitude):
        if len(route.boundary_latitude) != n + 1 or len(route.boundary_longitude) != n + 1:
            _problem('geometry_points', len(route.boundary_latitude),
                     f"expected {n + 1}, one GPS position per segment boundary (or 0: no geometry)")
        for name, values, limit in (('latitude', route.boundary_latitude, 90.0),
                                    ('longitude', route.boundary_longitude, 180.0)):
            values = np.asarray(values, float)
            _finite(f'boundary_lat_lon_deg ({name})', values)
            if np.max(np.abs(values)) > limit:
                _problem(f'boundary_lat_lon_deg ({name})', float(values[np.argmax(np.abs(values))]),
                         f"outside [-{limit:g}, {limit:g}] degrees")
    if np.any(np.asarray(route.boundary_speed) < 0.0):
        _problem('boundary_speed_mps', float(np.min(route.boundary_speed)), 'negative speed')
    for name in ('initial_soc', 'final_soc'):
        value = getattr(plan, name)
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            _problem(name, value, 'expected a SoC in [0, 1]')
    low, high = (0.0, 1.0) if soc_window is None else (max(0.0, soc_window[0] - SOC_WINDOW_TOLERANCE),
                                                        min(1.0, soc_window[1] + SOC_WINDOW_TOLERANCE))
    method = PLAN_METHODS[plan.method]
    _check_soc_profile('soc_reference', plan.soc_reference, n, (low, high), method.cost_to_go, '')
    if not math.isfinite(plan.lambda0):
        _problem('lambda0', plan.lambda0, 'expected a finite equivalence factor, EUR per unit SoC')
    if method.cost_to_go:
        grid = np.asarray(plan.soc_grid, float)
        if len(grid) < 2:
            _problem('soc_grid', len(grid), f"a {plan.method} plan needs a SoC grid of at least 2 points")
        _finite('soc_grid', grid)
        step = np.diff(grid)
        if np.any(step <= 0.0):
            _problem('soc_grid', float(grid[int(np.flatnonzero(step <= 0.0)[0]) + 1]), 'not increasing')
        if np.ptp(step) > 1e-3 * step.mean() + 1e-7:
            _problem('soc_grid', f"steps {step.min():.6g}..{step.max():.6g}", 'not uniform')
        if grid[0] < -0.1 or grid[-1] > 1.1:
            _problem('soc_grid', f"{grid[0]:.3f}..{grid[-1]:.3f}", 'outside [0, 1] by more than 0.1')
        cost = np.asarray(plan.cost_to_go)
        if cost.shape != (n + 1, len(grid)):
            _problem('cost_to_go', 'x'.join(map(str, cost.shape)) or '0',
                     f"expected {n + 1} x {len(grid)} values for the route and SoC grid")
        _finite('cost_to_go', cost.ravel())
    if plan.calibration is not None:
        _check_soc_profile('calibration_soc_reference', plan.calibration.soc_reference, n, (low, high), True,
                           ' (or none)')
    return plan


def _check_soc_profile(name, values, n, window, may_be_empty, none_hint):
    """A SoC per route boundary (n + 1 values, or none where ``may_be_empty``), finite and
    within ``window``; InputError naming ``name`` otherwise."""
    values = np.asarray(values, float)
    if len(values) != n + 1 and not (may_be_empty and len(values) == 0):
        _problem(name, len(values), f"expected {n + 1} values, one per segment boundary{none_hint}")
    _finite(name, values)
    low, high = window
    if values.size and (values.min() < low or values.max() > high):
        worst = values.min() if values.min() < low else values.max()
        _problem(name, round(float(worst), 4), f"outside the SoC window [{low:.2f}, {high:.2f}]")


def plan_from_msg(msg, soc_window=None):
    """A validated Plan from a DischargePlan message (rclpy or rosbags); InputError if it
    is malformed (see ``validate_plan``)."""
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
    method = METHOD_BY_ID.get(int(msg.method))
    if method is None:
        raise InputError('plan', 'method', int(msg.method), f"unknown method; expected one of {sorted(METHOD_BY_ID)}")
    points, pairs = int(msg.geometry_points), arrays('boundary_lat_lon_deg')
    if pairs.size != 2 * points:
        raise InputError('plan', 'boundary_lat_lon_deg', pairs.size,
                         f"expected 2 x geometry_points = {2 * points} values (latitude, longitude per boundary)")
    route = RouteModel(msg.route_id, boundaries, arrays('boundary_speed_mps'), arrays('boundary_altitude_m'),
                       boundary_latitude=pairs[0::2], boundary_longitude=pairs[1::2])
    plan = Plan(route_id=msg.route_id, method=method, route=route, initial_soc=msg.initial_soc,
                final_soc=msg.final_soc, soc_reference=arrays('soc_reference'), lambda0=msg.lambda0, soc_grid=grid,
                cost_to_go=cost, predicted_fuel_kg=msg.predicted_fuel_kg, predicted_cost_eur=msg.predicted_cost_eur,
                solver=msg.solver, status=msg.status, solve_time_s=msg.solve_time_s,
                stamp_ns=msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                calibration=calibration_from_msg(msg))
    return validate_plan(plan, soc_window)


def calibration_from_msg(msg):
    """The plan message's calibration, None where it has none (calibration_trips 0)."""
    if int(msg.calibration_trips) <= 0:
        return None
    values = {name: getattr(msg, f'calibration_{name}') for name in PlanCalibration.FIELDS}
    calibration = PlanCalibration(**{name: int(v) if name == 'trips' else float(v) for name, v in values.items()},
                                  soc_reference=tuple(float(x) for x in msg.calibration_soc_reference))
    limits = {'price_scale': lambda v: v > 0.0, 'kp': lambda v: v >= 0.0, 'landing_min_m': lambda v: v > 0.0}
    for name in PlanCalibration.FIELDS[1:]:
        value = getattr(calibration, name)
        if not math.isfinite(value) or not limits.get(name, lambda v: True)(value):
            raise InputError('plan', f'calibration_{name}', value,
                             'expected a finite price scale > 0, kp >= 0 and landing distance > 0')
    return calibration


def load_plan(path, soc_window=None):
    """Read and validate the (last) plan of a plan bag written by ``Plan.save`` or recorded
    from /phev/plan."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    from phev_core.bag_types import typestore

    path = Path(path)
    if not path.exists():
        raise InputError(path, 'plan', str(path), 'does not exist')
    store = typestore()
    try:
        with Reader(path) as reader:
            connections = [c for c in reader.connections if PLAN.matches(c.topic)]
            if not connections:
                raise InputError(path, PLAN.absolute, sorted(c.topic for c in reader.connections), 'topic missing')
            messages = [raw for _, _, raw in reader.messages(connections=connections)]
    except InputError:
        raise
    except (ReaderError, OSError, ValueError, KeyError) as error:
        raise InputError(path, 'plan', str(path),
                         f"not a readable plan bag ({type(error).__name__}: {error})") from None
    if not messages:
        raise InputError(path, PLAN.absolute, 0, 'no plan message')
    try:
        msg = store.deserialize_cdr(messages[-1], PLAN.type)
    except Exception as error:       # garbage bytes with the right type name
        raise InputError(path, PLAN.absolute, f"{len(messages[-1])} bytes",
                         f"not a DischargePlan message of this phev_msgs ({type(error).__name__}: {error}); "
                         f"a plan bag written before the message gained calibration_soc_reference (2026-12-21) "
                         f"has to be computed again (`plan`, `calibrate`, `fleet_plan`)") from None
    try:
        return plan_from_msg(msg, soc_window)
    except InputError as error:
        raise InputError(path, error.field, error.value, error.problem) from None
