"""The engine decision with a preview of the trip: what foresight is worth to a controller
that prices charge with one constant (the decomposition of the gap between the
constant-lambda ECMS and the hindsight bound, Sec. 5's yardsticks).

The hindsight bound (phev_planner.hindsight) knows the whole trip and carries the SoC in
its state. A controller with a constant price of charge lambda needs no SoC state: each
1 s stage costs fuel + (-lambda) x the charge it draws (the cell current at the
window's mid OCV), on the plant's own component maps and gear schedule
(phev_planner.plant_physics), and the only thing that couples the stages is the engine
state, whose off-to-on switch costs the restart fuel. With a preview of ``horizon``
stages of the trip as driven, the decision at stage k is that of a two-state DP over
stages k .. k + horizon - 1 (no cost beyond the horizon), entered with the engine state
that stage k was entered with: a receding-horizon controller. ``horizon`` 0 previews the
whole trip (one DP). A preview of 1 stage still knows the next second's mean demand.

This is a relaxation used to measure, not a causal controller: the preview is the trip
as driven, and lambda is chosen in hindsight (tools/decompose.py bisects it so that the
decisions, replayed in the plant, land on x_f).

``predicted_stages`` replaces the preview after the current stage by what a car could
know: from its odometer, speed and acceleration at the stage's start (the current
stage's, which its demand tells), the speed goes on changing at that acceleration for
``persist_s``, then settles from its own to the route model's speed at the position it
would reach (exponentially, ``settle_s``), the grade is the route model's, and the gear follows the plant's shift
rule (one shift a stage on the engine speed's up- and downshift thresholds) from the gear
the car is in. The decision then needs no knowledge of the trip beyond the current
stage's demand; lambda is still chosen in hindsight.
"""

from dataclasses import dataclass

import numpy as np

from phev_core.components import cell_current_many
from phev_core.quasi_static import FUEL_PRICE_EUR_PER_KG
from phev_core.road import GradeProfile
from phev_planner.hindsight import DrivenRoute, driven_route
from phev_planner.plant_physics import PlantPhysics
from phev_planner.segments import segment_inputs


@dataclass
class StageOptions:
    """Per 1 s stage and control: fuel cost EUR, cell current A (NaN: infeasible), the
    control's engine state, engine torque and inverter state; the stage lengths."""

    fuel_cost: np.ndarray         # N x C
    current: np.ndarray           # N x C
    engine_on: np.ndarray         # C
    engine_torque: np.ndarray     # N x C
    inverter_idle: np.ndarray     # N x C
    stage_s: np.ndarray           # N
    capacity_c: float
    start_cost: float


def stage_options(model, trip, initial_soc, final_soc, gear_schedule=None, torque_levels=32):
    """Every stage's controls on the plant's physics, as the bound's DP sees them."""
    v = model.vehicle
    route = driven_route(trip)
    inputs = segment_inputs(route, model, tolerance=np.inf)
    physics = PlantPhysics(v, gear_schedule)
    controls = physics.controls(inputs, torque_levels)
    ocv = float(physics.ocv(np.array([0.5 * (initial_soc + final_soc)]))[0])
    current = cell_current_many(ocv, controls['battery_power'], v.cells_in_series, v.cell_resistance)
    usable = controls['feasible'] & np.isfinite(current) & (current <= v.cell_current_max) \
        & (current >= v.cell_current_min)
    return StageOptions(controls['fuel_cost'], np.where(usable, current, np.nan), controls['on'][0] > 0,
                        controls['engine_torque'], controls['inverter_idle'], inputs.time, v.cell_capacity_c,
                        FUEL_PRICE_EUR_PER_KG * model.start_fuel_kg)


@dataclass
class PredictedStages:
    """Per stage k, the ``horizon`` - 1 stages after it as predicted at k (row k m + j - 1
    for the j-th): fuel cost EUR and cell current A (NaN: infeasible) per control."""

    fuel_cost: np.ndarray         # (N m) x C
    current: np.ndarray           # (N m) x C
    engine_on: np.ndarray         # C
    horizon: int


def predicted_stages(model, route_model, trip, initial_soc, final_soc, horizon, gears, shift_speeds, settle_s=10.0,
                     torque_levels=16, persist_s=0.0, known=()):
    """The stages a car would predict after each 1 s stage of ``trip`` from its odometer,
    its speed, its gear (``gears``, per stage, as the plant's shift schedule has it) and
    ``route_model`` (module docstring); ``shift_speeds`` the plant's (upshift, downshift)
    engine speeds, rad/s. ``known``: the parts of the prediction taken from the trip as
    driven instead, to measure what each part's error costs: 'speed' (the trip's own
    speeds over the horizon) and 'grade' (the road slope the plant replays, at the
    predicted positions)."""
    unknown = set(known) - {'speed', 'grade'}
    if unknown:
        raise ValueError(f"known = {sorted(unknown)}: expected 'speed' and/or 'grade'")
    v = model.vehicle
    n, m = int(np.floor(trip.duration_s + 1e-9)), horizon - 1
    if m < 1:
        raise ValueError(f"horizon = {horizon}: a prediction needs a horizon of at least 2 stages")
    times = np.arange(n + 1, dtype=float)
    ends = np.interp(times, trip.time_s, trip.speed_mps)
    speed, acceleration = ends[:n], np.diff(ends)
    odometer = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]))))[:n]
    boundaries, length = route_model.boundaries_m, route_model.boundaries_m[-1]
    slope = np.diff(route_model.boundary_altitude) / np.diff(boundaries)
    route_speed = lambda z: np.interp(np.minimum(z, length), boundaries, route_model.boundary_speed)
    if 'speed' in known:
        # the trip's own speeds at the stages' ends (held at the last past the trip's end)
        predicted = ends[np.minimum(np.arange(n)[:, None] + np.arange(m + 2)[None, :], n)]
        position = odometer[:, None] + np.concatenate(
            (np.zeros((n, 1)), np.cumsum(0.5 * (predicted[:, 1:] + predicted[:, :-1]), axis=1)), axis=1)
    else:
        predicted, position = predicted_speeds(speed, acceleration, odometer, route_speed, m + 1, settle_s, persist_s)
    mean = 0.5 * (predicted[:, 1:m + 1] + predicted[:, 2:m + 2]).ravel()
    middle = (position[:, 1:m + 1] + 0.5 * 0.5 * (predicted[:, 1:m + 1] + predicted[:, 2:m + 2])).ravel()
    if 'grade' in known:
        road = GradeProfile(trip)
        grade = np.array([road.at(z) for z in middle])
    else:
        segment = np.clip(np.searchsorted(boundaries, np.minimum(middle, length)) - 1, 0, len(slope) - 1)
        grade = np.arctan(slope[segment])
    route = DrivenRoute(route_model.route_id, np.concatenate(([0.0], np.cumsum(mean))), mean,
                        (predicted[:, 2:m + 2] - predicted[:, 1:m + 1]).ravel(), grade, np.ones(n * m))
    inputs = segment_inputs(route, model, tolerance=np.inf)
    physics = PlantPhysics(v, _shifted_gears(v, np.asarray(gears, np.int64)[:n], inputs.motor_speed.reshape(n, m),
                                             *shift_speeds).ravel())
    controls = physics.controls(inputs, torque_levels)
    ocv = float(physics.ocv(np.array([0.5 * (initial_soc + final_soc)]))[0])
    current = cell_current_many(ocv, controls['battery_power'], v.cells_in_series, v.cell_resistance)
    usable = controls['feasible'] & np.isfinite(current) & (current <= v.cell_current_max) \
        & (current >= v.cell_current_min)
    return PredictedStages(controls['fuel_cost'], np.where(usable, current, np.nan), controls['on'][0] > 0, horizon)


def predicted_speeds(speed, acceleration, odometer, route_speed, stages, settle_s, persist_s):
    """(speed m/s, position m) at the ends of ``stages`` 1 s stages, column j the j-th, from
    each row's ``speed``, ``acceleration`` and ``odometer`` (column 0): the deviation from the
    route model's speed (``route_speed(position)``) grows at the acceleration for
    ``persist_s``, then decays in ``settle_s``; speeds never negative."""
    gap = speed - route_speed(odometer)
    predicted, position = np.empty((speed.size, stages + 1)), np.empty((speed.size, stages + 1))
    predicted[:, 0], position[:, 0] = speed, odometer
    for j in range(1, stages + 1):
        deviation = gap + acceleration * min(j, persist_s)
        predicted[:, j] = np.maximum(route_speed(position[:, j - 1])
                                     + deviation * np.exp(-max(j - persist_s, 0.0) / settle_s), 0.0)
        position[:, j] = position[:, j - 1] + 0.5 * (predicted[:, j] + predicted[:, j - 1])
    return predicted, position


def _shifted_gears(vehicle, gears, motor_speed, upshift, downshift):
    """Per row (a stage's prediction), the gear of each predicted stage: the plant's rule
    from the row's current gear, one shift per stage."""
    ratios = np.asarray(vehicle.gear_ratios)
    gear = gears.copy()
    out = np.empty(motor_speed.shape, np.int64)
    for j in range(motor_speed.shape[1]):
        speed = motor_speed[:, j] * ratios[gear - 1]
        down = (gear > 1) & (speed < downshift)
        up = ~down & (gear < len(ratios)) & (speed > upshift)
        gear = gear - down + up
        out[:, j] = gear
    return out


def _best_by_engine_state(fuel_cost, current, engine_on, weight):
    cost = np.where(np.isnan(current), np.inf, fuel_cost + weight * np.nan_to_num(current))
    cost_on, cost_off = np.where(engine_on, cost, np.inf), np.where(~engine_on, cost, np.inf)
    return cost_on.min(axis=1), cost_off.min(axis=1), cost_on.argmin(axis=1), cost_off.argmin(axis=1)


def preview_decisions(options, lam, horizon=0, predicted=None):
    """Per stage (engine on, engine torque, inverter idle) of the receding-horizon engine
    decision at the constant price ``lam`` (EUR per unit SoC, <= 0) with a preview of
    ``horizon`` stages (0: the whole trip) of the trip as driven, or with ``predicted``
    (PredictedStages, its own horizon) after the current stage."""
    best_on, best_off, pick_on, pick_off = _best_by_engine_state(
        options.fuel_cost, options.current, options.engine_on, -lam * options.stage_s[:, None] / options.capacity_c)
    n, start = len(best_on), options.start_cost
    if predicted is not None:
        horizon = predicted.horizon
        future_on, future_off, _, _ = _best_by_engine_state(predicted.fuel_cost, predicted.current,
                                                            predicted.engine_on, -lam / options.capacity_c)
        # a predicted stage nothing can serve (beyond the powertrain) costs as much as any
        future_on, future_off = (np.where(np.isfinite(a), a, 1e3).reshape(n, horizon - 1)
                                 for a in (future_on, future_off))
    if predicted is None and (horizon <= 0 or horizon >= n):
        # one DP over the whole trip: from stage k on, the value entering off / on
        switch_on = np.empty((n, 2), bool)
        value_off, value_on = 0.0, 0.0
        for k in range(n - 1, -1, -1):
            run_on, run_off = best_on[k] + value_on, best_off[k] + value_off
            switch_on[k] = (run_on + start < run_off, run_on < run_off)
            value_off, value_on = min(run_off, run_on + start), min(run_off, run_on)
        decide = lambda k, entering: switch_on[k, entering]
    else:
        # every stage's own DP over its horizon, all stages at once: values[k] of stage k's
        # window from its stage k + j on, j = horizon - 1 .. 0
        padded_on = np.concatenate((best_on, np.zeros(horizon)))
        padded_off = np.concatenate((best_off, np.zeros(horizon)))
        stages = np.arange(n)
        value_off, value_on = np.zeros(n), np.zeros(n)
        for j in range(horizon - 1, 0, -1):
            if predicted is not None:
                stage_on, stage_off = future_on[:, j - 1], future_off[:, j - 1]
            else:
                inside = stages + j < n
                stage_on = np.where(inside, padded_on[np.minimum(stages + j, n + horizon - 1)], 0.0)
                stage_off = np.where(inside, padded_off[np.minimum(stages + j, n + horizon - 1)], 0.0)
            run_on, run_off = stage_on + value_on, stage_off + value_off
            value_off, value_on = np.minimum(run_off, run_on + start), np.minimum(run_off, run_on)
        run_on, run_off = best_on + value_on, best_off + value_off
        first = np.stack((run_on + start < run_off, run_on < run_off), axis=1)
        decide = lambda k, entering: first[k, entering]
    engine_on = np.zeros(n, bool)
    entering = 0
    for k in range(n):
        engine_on[k] = decide(k, entering) and np.isfinite(best_on[k]) or not np.isfinite(best_off[k])
        entering = int(engine_on[k])
    chosen = np.where(engine_on, pick_on, pick_off)
    rows = np.arange(n)
    return engine_on, options.engine_torque[rows, chosen], options.inverter_idle[rows, chosen]
