"""The ECMS of Sec. 5.1 compiled (numba): the Eq. 19 split (``best_split``), the 0.5 Hz
engine decision (``ecms_step``) and the equivalence-factor laws of Eqs. 20-23
(``law_value``), the one implementation of what phev_ecms.ecms and
phev_ecms.equivalence document.

Arrays: ``data`` (ECMS constants at E_* slots and the quasi-static model's tables,
built by ``ecms_data``), ``state`` (E_ENGINE_ON, E_NEXT_DECISION, E_LAST_LAMBDA), a law's
``law_data`` (W_* slots, ``law_data``) and ``law_state`` (its PI integrator and its last
match of the GPS fix on the plan's route, ``route_position``).
``ecms_controller`` has phev_core.compiled.CONTROLLER_SIGNATURE: the plant's compiled
loop calls it once per step.
"""

import math
from dataclasses import dataclass

import numpy as np

from phev_core.compiled import (CONTROLLER_SIGNATURE, FlatData, battery_power_limits, bilinear, bisect_right,
                                cell_current, compiled, compiled_with, locate, pack_table1, table1)
from phev_core.quasi_static import FUEL_PRICE_EUR_PER_KG, GRAVITY
from phev_ecms.route_matching import MATCH_SLOTS, matched_position, pack_geometry

MAX_GEARS = 8
(E_STEP, E_START_PENALTY, E_DECISION_PERIOD, E_FUEL_PRICE, E_FINAL_RATIO, E_FINAL_EFFICIENCY, E_GEARS, E_IDLE_SPEED,
 E_ENGINE_TOP_SPEED, E_CELLS, E_RESISTANCE, E_CAPACITY, E_CURRENT_MIN, E_CURRENT_MAX, E_SOC_MIN, E_SOC_MAX, E_AUX,
 E_A0, E_A1, E_D0, E_D1, E_D2, E_ENGINE_MAX_TORQUE, E_MOTOR_MAX_TORQUE, E_MOTOR_MIN_TORQUE, E_FUEL_ROWS,
 E_D3, E_GEAR_RATIO) = range(28)
E_GEAR_EFFICIENCY = E_GEAR_RATIO + MAX_GEARS
# the car's speed per motor speed (wheel radius / final drive ratio) and the SoC a stop from a
# speed returns (QuasiStaticModel.stop_recovery_soc), for the calibrated laws' energy state
E_METRES_PER_MOTOR_RADIAN = E_GEAR_EFFICIENCY + MAX_GEARS
E_STOP_RECOVERY = E_METRES_PER_MOTOR_RADIAN + 1
# the engine decision's preview (``preview_advantage``): its stages (0: none), the time in
# which the predicted speed settles from the car's own to the route model's, Eq. 1's
# road-load terms, the gearbox's shift speeds and how long the car's acceleration is
# predicted to persist
(E_PREVIEW_STAGES, E_PREVIEW_SETTLE, E_MASS, E_DRAG, E_ROLLING, E_EQUIVALENT_MASS, E_WHEEL_RADIUS, E_UPSHIFT,
 E_DOWNSHIFT, E_PREVIEW_PERSIST) = range(E_STOP_RECOVERY + 1, E_STOP_RECOVERY + 11)
E_SLOTS = E_PREVIEW_PERSIST + 1
E_ENGINE_ON, E_NEXT_DECISION, E_LAST_LAMBDA = range(3)
ECMS_STATE_SLOTS = 3

# laws: kinds are the PowertrainCommand.STRATEGY_* ids
LAW_SOC_REFERENCE, LAW_COST_TO_GO, LAW_CDCS, LAW_COST_TO_GO_PI = 0, 1, 2, 3
# the same arithmetic with a plan's closed-loop calibration (price scale, landing gain)
LAW_SOC_REFERENCE_CALIBRATED, LAW_COST_TO_GO_CALIBRATED = 4, 5
(W_KIND, W_KP, W_KI, W_INTEGRAL_LIMIT, W_LAMBDA0, W_FINAL_SOC, W_SWITCH_SOC, W_REFERENCE, W_SLOPE,
 W_LANDING_LENGTH, W_LANDING_MIN, W_GEOMETRY, W_ROUTE_SPEED, W_PREVIEW_ROUTE) = range(14)
W_SLOTS = 14
# the PI's integrator, the GPS match's state (route_matching's MATCH_SLOTS from I_MATCH on) and
# the route position of the last call (for the node's log and the tests)
I_INTEGRAL, I_LAST_TIME, I_HAS_LAST_TIME = range(3)
I_MATCH = 3
I_POSITION = I_MATCH + MATCH_SLOTS
LAW_STATE_SLOTS = I_POSITION + 1



def pack_fuel_rows(speeds, rows, kinks):
    """The fuel envelope per map speed: [n, speeds, row offsets (from this table's start)],
    then per row [m, slopes (m), offsets (m), kinks (m - 1)]."""
    n = len(speeds)
    parts, position = [], 1 + 2 * n
    starts = []
    for pieces, row_kinks in zip(rows, kinks):
        starts.append(position)
        packed = np.concatenate(([len(pieces)], [s for s, _ in pieces], [o for _, o in pieces], row_kinks))
        parts.append(packed)
        position += packed.size
    return np.concatenate([[n], np.asarray(speeds, float), np.asarray(starts, float)] + parts)


@dataclass(frozen=True)
class PreviewSettings:
    """The engine decision's preview: ``horizon_s`` of the route ahead (0: none, the paper's
    ECMS) in stages of the decision period; the predicted speed settles from the car's own
    to the route model's in ``settle_s``; the gearbox shifts up and down at these engine
    speeds, rad/s (the car's own shift schedule); the car's acceleration (from its wheel
    torque demand) is predicted to go on for ``persist_s`` before the speed settles (0:
    the speed settles from the start)."""

    horizon_s: float = 0.0
    settle_s: float = 10.0
    upshift_speed: float = 230.0
    downshift_speed: float = 110.0
    persist_s: float = 0.0


def ecms_data(model, step_s, decision_period_s, preview=PreviewSettings()):
    scalar = model.scalar()
    v = model.vehicle
    if len(v.gear_ratios) > MAX_GEARS:
        raise ValueError(f"at most {MAX_GEARS} gears are supported, the vehicle has {len(v.gear_ratios)}")
    flat = FlatData(E_SLOTS)
    for slot, value in ((E_STEP, step_s), (E_START_PENALTY, FUEL_PRICE_EUR_PER_KG * model.start_fuel_kg),
                        (E_DECISION_PERIOD, decision_period_s), (E_FUEL_PRICE, FUEL_PRICE_EUR_PER_KG),
                        (E_FINAL_RATIO, v.final_drive_ratio), (E_FINAL_EFFICIENCY, v.final_drive_efficiency),
                        (E_GEARS, len(v.gear_ratios)), (E_IDLE_SPEED, v.engine_idle_speed),
                        (E_ENGINE_TOP_SPEED, float(v.engine_max_torque.x[-1])), (E_CELLS, v.cells_in_series),
                        (E_RESISTANCE, v.cell_resistance), (E_CAPACITY, v.cell_capacity_c),
                        (E_CURRENT_MIN, v.cell_current_min), (E_CURRENT_MAX, v.cell_current_max),
                        (E_SOC_MIN, v.soc_min), (E_SOC_MAX, v.soc_max), (E_AUX, scalar.aux_battery_power),
                        (E_A0, scalar.a0), (E_A1, scalar.a1),
                        (E_METRES_PER_MOTOR_RADIAN, v.wheel_radius / v.final_drive_ratio),
                        (E_PREVIEW_STAGES, int(round(preview.horizon_s / decision_period_s))),
                        (E_PREVIEW_SETTLE, preview.settle_s), (E_MASS, v.mass),
                        (E_DRAG, 0.5 * v.air_density * v.drag_coefficient * v.frontal_area),
                        (E_ROLLING, v.rolling_resistance), (E_EQUIVALENT_MASS, v.equivalent_mass),
                        (E_WHEEL_RADIUS, v.wheel_radius), (E_UPSHIFT, preview.upshift_speed),
                        (E_DOWNSHIFT, preview.downshift_speed), (E_PREVIEW_PERSIST, preview.persist_s)):
        flat.set(slot, value)
    flat.table(E_STOP_RECOVERY, pack_table1(*model.stop_recovery_table()))
    for g in range(MAX_GEARS):
        flat.set(E_GEAR_RATIO + g, v.gear_ratios[g] if g < len(v.gear_ratios) else 0.0)
        flat.set(E_GEAR_EFFICIENCY + g, v.gear_efficiencies[g] if g < len(v.gear_ratios) else 0.0)
    for slot, table in zip((E_D0, E_D1, E_D2, E_D3), scalar.d):
        flat.table(slot, table.packed)
    flat.table(E_ENGINE_MAX_TORQUE, scalar.engine_max_torque.packed)
    flat.table(E_MOTOR_MAX_TORQUE, scalar.motor_max_torque.packed)
    flat.table(E_MOTOR_MIN_TORQUE, scalar.motor_min_torque.packed)
    flat.table(E_FUEL_ROWS, pack_fuel_rows(scalar.fuel_speeds, scalar.fuel_rows, scalar.fuel_row_kinks))
    return flat.array()


# --- the fuel envelope -------------------------------------------------------------------
@compiled
def _piece(data, row, torque):
    m = int(data[row])
    index = bisect_right(data, row + 1 + 2 * m, m - 1, torque)
    return data[row + 1 + index], data[row + 1 + m + index]


@compiled
def _fuel_rows(data, engine_speed):
    base = int(data[E_FUEL_ROWS])
    n = int(data[base])
    i, w = locate(data, base + 1, n, engine_speed)
    return base + int(data[base + 1 + n + i]), base + int(data[base + 2 + n + i]), w


@compiled
def fuel_rate_and_slope(data, engine_speed, engine_torque):
    """Fuel rate [kg/s] and its right derivative in torque (the active pieces' slopes)."""
    row0, row1, w = _fuel_rows(data, engine_speed)
    s0, o0 = _piece(data, row0, engine_torque)
    s1, o1 = _piece(data, row1, engine_torque)
    slope = s0 + w * (s1 - s0)
    return slope * engine_torque + o0 + w * (o1 - o0), slope


# --- pieces of Eq. 19 ----------------------------------------------------------------------
@compiled
def motor_power(d0, d1, d2, d3, torque):
    """The model's motor electric power (phev_core.quasi_static, Eq. 3 with d3 |T|)."""
    return (d0 * torque + d1) * torque + d2 + d3 * abs(torque)


@compiled
def motor_torque_at_power(d0, d1, d2, d3, power):
    """The larger root of d0 T^2 + (d1 +- d3) T + d2 = power on the branch of the power's
    side of P(0) = d2; NaN where even the least-power torque draws more than ``power``."""
    slope = d1 + d3 if power >= d2 else d1 - d3
    disc = slope * slope - 4.0 * d0 * (d2 - power)
    if disc < 0.0:
        return math.nan
    return (-slope + math.sqrt(disc)) / (2.0 * d0)


@compiled
def _battery(data, motor_power, ocv):
    """Cell current for a motor electric power; NaN beyond the cells' maximum power."""
    return cell_current(ocv, motor_power + data[E_AUX], data[E_CELLS], data[E_RESISTANCE])


@compiled
def _motor_range(data, motor_speed, soc, ocv, d0, d1, d2, d3):
    """Motor torque range from its map limits and the battery's current and SoC limits (as
    the plant enforces them: no motor discharge at soc_min, no charging at soc_max)."""
    t_min = table1(data, int(data[E_MOTOR_MIN_TORQUE]), motor_speed)
    t_max = table1(data, int(data[E_MOTOR_MAX_TORQUE]), motor_speed)
    aux = data[E_AUX]
    p_low, p_high = battery_power_limits(ocv, data[E_CELLS], data[E_RESISTANCE], data[E_CURRENT_MIN],
                                         data[E_CURRENT_MAX])
    p_low, p_high = p_low - aux, p_high - aux
    if soc <= data[E_SOC_MIN]:
        p_high = min(p_high, 0.0)
    if soc >= data[E_SOC_MAX]:
        p_low = max(p_low, -aux)
    # P(T) rises with T over the motor's range (the vertex of its generating branch lies
    # far on the generating side), so each power limit bounds T by the right-hand root
    upper = motor_torque_at_power(d0, d1, d2, d3, p_high)
    # no root: even the least-power torque (the generating branch's vertex) exceeds the
    # discharge limit (take it), or every torque draws more than the charging limit (no bound)
    t_max = min(t_max, -(d1 - d3) / (2.0 * d0) if upper != upper else upper)
    lower = motor_torque_at_power(d0, d1, d2, d3, p_low)
    if lower == lower:
        t_min = max(t_min, lower)
    return t_min, t_max


@compiled
def _battery_term(data, engine, shaft, gain, weight, ocv, d0, d1, d2, d3):
    """The battery part of the right derivative d(cost)/d(T_ice), weight g dI/dP dP/dT_em
    (decreasing in T_ice; at T_em = 0 the generating branch's slope, as T_em falls with
    T_ice); inf beyond the cells' power (more engine torque helps there)."""
    motor = shaft - gain * engine
    power = motor_power(d0, d1, d2, d3, motor) + data[E_AUX]
    cells = data[E_CELLS]
    disc = ocv * ocv - 4.0 * data[E_RESISTANCE] * power / cells
    if disc <= 0.0:
        return math.inf
    di_dp = 1.0 / (cells * math.sqrt(disc))          # = 1 / (n (V - 2 R I))
    return weight * gain * di_dp * (2.0 * d0 * motor + d1 + (d3 if motor > 0.0 else -d3))


@compiled
def _fuel_slope(data, engine_speed, engine):
    return data[E_FUEL_PRICE] * data[E_STEP] * fuel_rate_and_slope(data, engine_speed, engine)[1]


@compiled
def _derivative(data, engine, slope, shaft, gain, weight, ocv, d0, d1, d2, d3):
    return slope - _battery_term(data, engine, shaft, gain, weight, ocv, d0, d1, d2, d3)


@compiled
def _minimise(data, shaft, gain, engine_speed, weight, low, high, ocv, d0, d1, d2, d3, tolerance):
    """Zero crossing of the increasing derivative on [low, high] (or the end where it has
    none). The fuel slope is constant between the envelope's kinks, so first the piece
    where the derivative changes sign is found (one evaluation per kink, in ascending
    order over both map rows' kinks, after the motor power's own kink at T_em = 0 where
    d3 > 0); the crossing is that piece's end kink (the slope jumps over zero) or the
    root of a smooth function inside it (Illinois)."""
    if _derivative(data, low, _fuel_slope(data, engine_speed, low), shaft, gain, weight, ocv, d0, d1, d2,
                   d3) >= 0.0:
        return low
    if _derivative(data, high, _fuel_slope(data, engine_speed, high), shaft, gain, weight, ocv, d0, d1, d2,
                   d3) <= 0.0:
        return high
    row0, row1, _ = _fuel_rows(data, engine_speed)
    m0, m1 = int(data[row0]), int(data[row1])
    kinks0, kinks1 = row0 + 1 + 2 * m0, row1 + 1 + 2 * m1
    a, b = low, high
    motor_kink = shaft / gain                  # the engine torque at which T_em = 0
    if d3 > 0.0 and low < motor_kink < high:
        # the one-sided derivatives next to the kink (motoring branch below, generating above)
        below, above = motor_kink - 1e-9, motor_kink + 1e-9
        below = _derivative(data, below, _fuel_slope(data, engine_speed, below), shaft, gain, weight, ocv, d0, d1, d2,
                            d3)
        above = _derivative(data, above, _fuel_slope(data, engine_speed, above), shaft, gain, weight, ocv, d0, d1, d2,
                            d3)
        if below < 0.0 <= above:
            return motor_kink                  # the minimum is at T_em = 0
        if above < 0.0:
            a = motor_kink
        else:
            b = motor_kink
    i0, i1 = 0, 0
    while i0 < m0 - 1 or i1 < m1 - 1:       # the two rows' kinks merged in ascending order
        if i1 >= m1 - 1 or (i0 < m0 - 1 and data[kinks0 + i0] <= data[kinks1 + i1]):
            kink = data[kinks0 + i0]
            i0 += 1
        else:
            kink = data[kinks1 + i1]
            i1 += 1
        if not a < kink < b:
            continue
        if _derivative(data, kink, _fuel_slope(data, engine_speed, kink), shaft, gain, weight, ocv, d0, d1,
                       d2, d3) < 0.0:
            a = kink
        else:
            b = kink
            break
    slope = _fuel_slope(data, engine_speed, a)            # the fuel slope on [a, b)
    if _derivative(data, b, slope, shaft, gain, weight, ocv, d0, d1, d2, d3) <= 0.0:
        return b                                          # the crossing is the kink at b
    # root of the increasing derivative with f(a) < 0 < f(b) (f may be -inf near a): Illinois
    fa = _derivative(data, a, slope, shaft, gain, weight, ocv, d0, d1, d2, d3)
    fb = _derivative(data, b, slope, shaft, gain, weight, ocv, d0, d1, d2, d3)
    side = 0
    if not math.isfinite(fa):
        fa = -abs(fb) * 1e3
    for _ in range(60):
        c = (a * fb - b * fa) / (fb - fa)
        fc = _derivative(data, c, slope, shaft, gain, weight, ocv, d0, d1, d2, d3)
        if not math.isfinite(fc):
            fc = -abs(fb) * 1e3
        if fc > 0.0:
            b, fb = c, fc
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = c, fc
            if side == 1:
                fb *= 0.5
            side = 1
        if b - a < tolerance:
            break
    return 0.5 * (a + b)


@compiled
def best_split(data, demand, motor_speed, gear, soc, lam, engine_on):
    """Minimise Eq. 19 (without the start penalty) for a fixed engine state. Returns
    (engine_on, engine torque, motor torque, cost EUR for one step, feasible)."""
    h = data[E_STEP]
    eta_f = data[E_FINAL_EFFICIENCY] if demand >= 0.0 else 1.0 / data[E_FINAL_EFFICIENCY]
    shaft = demand / (eta_f * data[E_FINAL_RATIO])
    d0 = table1(data, int(data[E_D0]), motor_speed)
    d1 = table1(data, int(data[E_D1]), motor_speed)
    d2 = table1(data, int(data[E_D2]), motor_speed)
    d3 = table1(data, int(data[E_D3]), motor_speed)
    ocv = data[E_A0] * soc + data[E_A1]
    t_min, t_max = _motor_range(data, motor_speed, soc, ocv, d0, d1, d2, d3)
    weight = -lam * h / data[E_CAPACITY]           # EUR per A of cell current (>= 0 for lam <= 0)
    if not engine_on:
        # beyond the regen limit the friction brakes take the rest of a braking demand
        motor = t_max if shaft > t_max else t_min if shaft < t_min else shaft
        feasible = shaft <= t_max + 1e-9
        current = _battery(data, motor_power(d0, d1, d2, d3, motor), ocv)
        if current != current:
            return False, 0.0, motor, math.inf, False
        return False, 0.0, motor, weight * current, feasible

    ratio = data[E_GEAR_RATIO + gear - 1]
    engine_speed = motor_speed * ratio
    idle = data[E_IDLE_SPEED]
    if engine_speed < idle and gear == 1:
        engine_speed = idle                          # launch with a slipping clutch (as the plant does)
    if not idle <= engine_speed <= data[E_ENGINE_TOP_SPEED]:
        return True, 0.0, 0.0, math.inf, False
    gain = data[E_GEAR_EFFICIENCY + gear - 1] * ratio
    e_max = table1(data, int(data[E_ENGINE_MAX_TORQUE]), engine_speed)
    # feasible engine torques: [0, e_max] and motor torque within [t_min, t_max]
    low = max(0.0, (shaft - t_max) / gain)
    high = min(e_max, (shaft - t_min) / gain)
    price = data[E_FUEL_PRICE]
    if low > high + 1e-9:
        # beyond the powertrain: full engine and motor torque, the rest is a shortfall; or,
        # braking beyond the regen limit with the engine on: idle engine, the brakes help
        if shaft > 0.0:
            engine, motor = e_max, t_max
        else:
            engine, motor = 0.0, t_min
        current = _battery(data, motor_power(d0, d1, d2, d3, motor), ocv)
        if current != current:
            return True, engine, motor, math.inf, False
        cost = price * h * fuel_rate_and_slope(data, engine_speed, engine)[0] + weight * current
        return True, engine, motor, cost, shaft <= 0.0
    if weight <= 0.0:
        engine = low                                 # charge is free: least fuel
    else:
        engine = _minimise(data, shaft, gain, engine_speed, weight, low, high, ocv, d0, d1, d2, d3, 0.01)
    motor = shaft - gain * engine
    current = _battery(data, motor_power(d0, d1, d2, d3, motor), ocv)
    if current != current:
        return True, engine, motor, math.inf, False
    fuel = price * h * fuel_rate_and_slope(data, engine_speed, engine)[0]
    return True, engine, motor, fuel + weight * current, True


@compiled
def ecms_step(state, data, time_s, demand, motor_speed, gear, soc, lam, advantage=0.0):
    """The command for one step: (engine_on, engine torque, motor torque), the engine
    decision taken every decision period (ecms.py's docstring); ``advantage`` EUR, what
    the stages after this period save when it ends with the engine on (the preview's,
    ``preview_advantage``; 0 without one). Between decisions only the
    split of the engine state kept is needed unless it is impossible (the motor alone
    cannot meet the demand, or the engine cannot run in the reported gear), so the other
    is computed only then: the same commands as computing both every step."""
    decision_due = time_s >= state[E_NEXT_DECISION]
    if not decision_due and state[E_ENGINE_ON] == 0.0:
        off_on, off_engine, off_motor, off_cost, off_feasible = best_split(data, demand, motor_speed, gear, soc, lam,
                                                                           False)
        if off_feasible:
            return off_on, off_engine, off_motor
        on_on, on_engine, on_motor, on_cost, on_feasible = best_split(data, demand, motor_speed, gear, soc, lam, True)
        if not math.isfinite(on_cost):
            return off_on, off_engine, off_motor
        state[E_ENGINE_ON] = 1.0                   # the motor alone cannot meet the demand
        return on_on, on_engine, on_motor
    on_on, on_engine, on_motor, on_cost, on_feasible = best_split(data, demand, motor_speed, gear, soc, lam, True)
    if not decision_due and math.isfinite(on_cost):
        return on_on, on_engine, on_motor          # the engine runs on until the next decision
    off_on, off_engine, off_motor, off_cost, off_feasible = best_split(data, demand, motor_speed, gear, soc, lam,
                                                                       False)
    if not math.isfinite(on_cost):                 # the engine cannot run in the reported gear
        state[E_ENGINE_ON] = 0.0
    elif not off_feasible:
        state[E_ENGINE_ON] = 1.0                   # the motor alone cannot meet the demand
    else:
        steps = data[E_DECISION_PERIOD] / data[E_STEP]
        start = 0.0 if state[E_ENGINE_ON] != 0.0 else data[E_START_PENALTY]
        state[E_ENGINE_ON] = 1.0 if (on_feasible and on_cost * steps + start < off_cost * steps + advantage) else 0.0
        state[E_NEXT_DECISION] = time_s + data[E_DECISION_PERIOD]
    if state[E_ENGINE_ON] != 0.0:
        return on_on, on_engine, on_motor
    return off_on, off_engine, off_motor


# --- equivalence-factor laws (Eqs. 20-23) ---------------------------------------------------
def law_data(kind, kp=0.0, ki=0.0, integral_limit=50.0, lambda0=0.0, final_soc=0.0, switch_soc=0.0,
             reference=None, slope=None, landing=None, geometry=None, route_speed=None, preview_route=None):
    """A law's constants; ``reference`` (positions, SoC) the SoC reference, ``slope``
    (positions, grid0, grid step, rows) dJ/dx on the plan's (z, x) grid; ``landing``
    (route length, least remaining distance) in m: the proportional gain grows as
    length / remaining distance (``landing_gain``), None: a constant gain; ``geometry``
    (positions m, latitudes, longitudes in degrees) the route's polyline, for the route
    position from the GPS fix (``route_position``), None: the odometer; ``route_speed``
    (positions, speeds m/s) the route model's speed, for the energy state the landing pull
    compares (``energy_state_offset``), None: the SoC alone; ``preview_route`` (positions,
    speeds m/s, altitudes m) the route model, for the engine decision's preview
    (``preview_advantage``), None: no preview."""
    flat = FlatData(W_SLOTS)
    if geometry is None:
        flat.set(W_GEOMETRY, -1.0)
    else:
        flat.table(W_GEOMETRY, pack_geometry(*geometry))
    length, least = (0.0, 0.0) if landing is None else landing
    for slot, value in ((W_KIND, kind), (W_KP, kp), (W_KI, ki), (W_INTEGRAL_LIMIT, integral_limit),
                        (W_LAMBDA0, lambda0), (W_FINAL_SOC, final_soc), (W_SWITCH_SOC, switch_soc),
                        (W_LANDING_LENGTH, length), (W_LANDING_MIN, least)):
        flat.set(slot, value)
    if reference is None:
        flat.set(W_REFERENCE, -1.0)
    else:
        flat.table(W_REFERENCE, pack_table1(*reference))
    if preview_route is None:
        flat.set(W_PREVIEW_ROUTE, -1.0)
    else:
        positions, speeds, altitudes = (np.asarray(values, float) for values in preview_route)
        flat.table(W_PREVIEW_ROUTE, np.concatenate(([positions.size], positions, speeds, altitudes)))
    if route_speed is None:
        flat.set(W_ROUTE_SPEED, -1.0)
    else:
        flat.table(W_ROUTE_SPEED, pack_table1(*route_speed))
    if slope is None:
        flat.set(W_SLOPE, -1.0)
    else:
        positions, grid0, grid_step, rows = slope
        rows = np.asarray(rows, float)
        flat.table(W_SLOPE, np.concatenate(([len(positions), rows.shape[1], grid0, grid_step],
                                            np.asarray(positions, float), rows.ravel())))
    return flat.array()


@compiled
def route_position(law_state, law_data, odometer, latitude, longitude):
    """Where on the route the car is [m]: the GPS fix matched to the law's ``geometry``
    (route_matching.matched_position), the odometer without geometry."""
    base = int(law_data[W_GEOMETRY])
    position = odometer if base < 0 else matched_position(law_state, I_MATCH, law_data, base, odometer, latitude,
                                                          longitude)
    law_state[I_POSITION] = position
    return position


@compiled
def landing_gain(law_data, position):
    """The factor on kp at ``position``: 1 without a landing schedule, else L / max(L - z,
    d_min). A SoC error e left at distance d to go has to be made up within d, so the price
    change it takes grows about as e / d: a gain that is loose early (the plan's price
    decides) and stiff near the end (the trip lands on x_f)."""
    length = law_data[W_LANDING_LENGTH]
    if length <= 0.0:
        return 1.0
    return length / max(length - position, law_data[W_LANDING_MIN])


@compiled
def _pi(law_state, law_data, time_s, error, position):
    """kp g(z) e + ki integral(e dt), g the landing gain, the integral clamped to
    +-integral_limit (anti-windup)."""
    if law_state[I_HAS_LAST_TIME] != 0.0 and time_s > law_state[I_LAST_TIME]:
        integral = law_state[I_INTEGRAL] + error * (time_s - law_state[I_LAST_TIME])
        limit = law_data[W_INTEGRAL_LIMIT]
        law_state[I_INTEGRAL] = min(max(integral, -limit), limit)
    law_state[I_LAST_TIME] = time_s
    law_state[I_HAS_LAST_TIME] = 1.0
    return law_data[W_KP] * landing_gain(law_data, position) * error + law_data[W_KI] * law_state[I_INTEGRAL]


@compiled
def _cost_to_go_slope(law_data, position, soc):
    """dJ/dx at (z, x): bilinear in the plan's positions and SoC grid (a uniform axis,
    located by arithmetic rather than by search)."""
    base = int(law_data[W_SLOPE])
    n, points = int(law_data[base]), int(law_data[base + 1])
    grid0, grid_step = law_data[base + 2], law_data[base + 3]
    i, w = locate(law_data, base + 4, n, position)
    u = (soc - grid0) / grid_step
    j = min(max(int(math.floor(u)), 0), points - 2)
    b = min(max(u - j, 0.0), 1.0)
    return bilinear(law_data, base + 4 + n + i * points + j, points, w, b)


@compiled
def energy_state_offset(law_data, data, position, motor_speed):
    """What the landing pull adds to its error reference - SoC so that it compares energy
    states, not SoCs: the SoC the plan's car would still get back by stopping from the
    route model's speed at ``position``, less what it gets back from the route's end speed
    (the plan's car lands on x_f still moving; the trip ends at rest), less what the car
    gets back by stopping from its own speed (stop_recovery_soc, in ``data``). Why: a
    car's kinetic energy is charge the battery gets back at its next stop (0.005 SoC from
    15 m/s). Without it the pull takes the charge a stop has just returned for a surplus,
    and misses the stop after the route's end: a trip that parks 200 m past the end of its
    route's geometry, where the law's position holds, reached it on its reference at 16 m/s
    and ended at 0.310. 0 without the route's speed or the vehicle's table."""
    speeds = int(law_data[W_ROUTE_SPEED])
    recovery = int(data[E_STOP_RECOVERY])
    if speeds < 0 or recovery < 0:
        return 0.0
    end_speed = law_data[speeds + 2 * int(law_data[speeds])]        # the speed table's last value
    planned = table1(data, recovery, table1(law_data, speeds, position))
    at_end = table1(data, recovery, end_speed)
    own = table1(data, recovery, abs(motor_speed) * data[E_METRES_PER_MOTOR_RADIAN])
    return planned - at_end - own


@compiled
def law_value(law_state, law_data, data, time_s, odometer, latitude, longitude, motor_speed, soc):
    """lambda [EUR per unit SoC] of the law in ``law_data`` (equivalence.py's docstring), at
    the car's route position (``route_position``); ``data`` the ECMS's (ecms_data), whose
    vehicle tables the calibrated laws' energy state reads."""
    position = route_position(law_state, law_data, odometer, latitude, longitude)
    kind = int(law_data[W_KIND])
    if kind == LAW_CDCS:
        if soc > law_data[W_SWITCH_SOC]:
            law_state[I_LAST_TIME] = time_s          # no integration while depleting
            law_state[I_HAS_LAST_TIME] = 1.0
            return 0.0
        return min(law_data[W_LAMBDA0] - _pi(law_state, law_data, time_s, law_data[W_FINAL_SOC] - soc, position), 0.0)
    if kind == LAW_SOC_REFERENCE or kind == LAW_SOC_REFERENCE_CALIBRATED:
        reference = table1(law_data, int(law_data[W_REFERENCE]), position)
        error = reference + energy_state_offset(law_data, data, position, motor_speed) - soc
        return min(law_data[W_LAMBDA0] - _pi(law_state, law_data, time_s, error, position), 0.0)
    slope = _cost_to_go_slope(law_data, position, soc)
    if kind == LAW_COST_TO_GO:
        return slope
    reference = table1(law_data, int(law_data[W_REFERENCE]), position)
    error = reference + energy_state_offset(law_data, data, position, motor_speed) - soc
    return min(slope - _pi(law_state, law_data, time_s, error, position), 0.0)


# --- the engine decision's preview ------------------------------------------------------------
# what a predicted stage costs in an engine state that cannot serve it (beyond the
# powertrain, or the motor alone short of the demand): more than any stage that can
PREVIEW_BEYOND_EUR = 1e3


@compiled
def _route_speed_and_grade(law_data, position):
    """The route model's speed [m/s] at ``position`` (held past its ends) and the road slope
    [rad] of the segment holding it."""
    base = int(law_data[W_PREVIEW_ROUTE])
    n = int(law_data[base])
    positions, speeds, altitudes = base + 1, base + 1 + n, base + 1 + 2 * n
    i, w = locate(law_data, positions, n, position)
    speed = law_data[speeds + i] + w * (law_data[speeds + i + 1] - law_data[speeds + i])
    rise = law_data[altitudes + i + 1] - law_data[altitudes + i]
    return speed, math.atan(rise / (law_data[positions + i + 1] - law_data[positions + i]))


@compiled
def _predicted_demand(data, speed0, speed1, period, grade):
    """Eq. 1's wheel torque [N m] over a stage that runs from ``speed0`` to ``speed1`` [m/s]."""
    speed = 0.5 * (speed0 + speed1)
    rolling = data[E_MASS] * GRAVITY * data[E_ROLLING] * math.cos(grade) if speed > 0.0 else 0.0
    force = (data[E_DRAG] * speed * speed + rolling + data[E_MASS] * GRAVITY * math.sin(grade)
             + data[E_EQUIVALENT_MASS] * (speed1 - speed0) / period)
    return data[E_WHEEL_RADIUS] * force


@compiled
def preview_advantage(data, law_data, position, motor_speed, gear, soc, lam, demand):
    """V_off - V_on [EUR]: what the stages after the current decision period cost less when
    it ends with the engine on than off, from a two-state DP (engine off / on, the start
    penalty on each off-to-on switch, no cost beyond the horizon) over the route ahead as
    the car predicts it. The prediction needs only the plan's route model and the car's
    own state: from its route position and speed, the speed goes on changing at the car's
    acceleration (its wheel torque ``demand`` against Eq. 1's road load on the route
    model's slope) for ``E_PREVIEW_PERSIST`` s, then settles exponentially
    (``E_PREVIEW_SETTLE``) from its own to the route model's at the position it would
    reach; the road slope is the route model's, and the gear follows the car's shift
    schedule (one shift a stage) from the gear it is in. Each stage costs Eq. 19's best
    split for either engine state at the current price and SoC; a stage nothing can serve
    costs PREVIEW_BEYOND_EUR."""
    period = data[E_DECISION_PERIOD]
    stages = int(data[E_PREVIEW_STAGES])
    steps = period / data[E_STEP]
    metres = data[E_METRES_PER_MOTOR_RADIAN]
    speed = abs(motor_speed) * metres
    route_speed, grade = _route_speed_and_grade(law_data, position)
    gap = speed - route_speed
    settle = max(data[E_PREVIEW_SETTLE], 1e-6)
    persist = data[E_PREVIEW_PERSIST]
    acceleration = 0.0
    if persist > 0.0:
        road = _predicted_demand(data, speed, speed, period, grade)        # the road load at a steady speed
        acceleration = (demand - road) / (data[E_WHEEL_RADIUS] * data[E_EQUIVALENT_MASS])
        if speed < 0.1:
            acceleration = max(acceleration, 0.0)      # a car held on its brakes stays, or drives off
    gears = int(data[E_GEARS])
    # the predicted speeds at the stages' ends, forward; then the DP, backward
    ends = np.empty(stages + 1)
    costs_on = np.empty(stages)
    costs_off = np.empty(stages)
    ends[0] = speed
    z = position
    for j in range(1, stages + 1):
        ahead, _ = _route_speed_and_grade(law_data, z)
        t = j * period
        deviation = gap + acceleration * min(t, persist)
        ends[j] = max(ahead + deviation * math.exp(-max(t - persist, 0.0) / settle), 0.0)
        z += period * 0.5 * (ends[j] + ends[j - 1])
    z = position + period * 0.5 * (ends[0] + ends[1])
    g = gear
    for j in range(1, stages):
        stage_length = period * 0.5 * (ends[j] + ends[j + 1])
        _, grade = _route_speed_and_grade(law_data, z + 0.5 * stage_length)
        z += stage_length
        stage_motor_speed = 0.5 * (ends[j] + ends[j + 1]) / metres
        engine_speed = stage_motor_speed * data[E_GEAR_RATIO + g - 1]
        if g > 1 and engine_speed < data[E_DOWNSHIFT]:
            g -= 1
        elif g < gears and engine_speed > data[E_UPSHIFT]:
            g += 1
        demand = _predicted_demand(data, ends[j], ends[j + 1], period, grade)
        cost_on = best_split(data, demand, stage_motor_speed, g, soc, lam, True)[3] * steps
        cost_off = best_split(data, demand, stage_motor_speed, g, soc, lam, False)
        costs_on[j] = cost_on if math.isfinite(cost_on) else PREVIEW_BEYOND_EUR
        # the motor alone short of the demand: the engine must run
        costs_off[j] = cost_off[3] * steps if (cost_off[4] and math.isfinite(cost_off[3])) else PREVIEW_BEYOND_EUR
    start = data[E_START_PENALTY]
    value_off, value_on = 0.0, 0.0
    for j in range(stages - 1, 0, -1):
        run_on, run_off = costs_on[j] + value_on, costs_off[j] + value_off
        value_off, value_on = min(run_off, run_on + start), min(run_off, run_on)
    return value_off - value_on


@compiled_with(CONTROLLER_SIGNATURE)
def ecms_controller(state, data, law_state, law_data, time_s, position, latitude, longitude, demand, motor_speed,
                    gear, soc):
    """Law + split for one step (the compiled EcmsController)."""
    lam = law_value(law_state, law_data, data, time_s, position, latitude, longitude, motor_speed, soc)
    state[E_LAST_LAMBDA] = lam
    advantage = 0.0
    if data[E_PREVIEW_STAGES] > 1.0 and law_data[W_PREVIEW_ROUTE] >= 0.0 and time_s >= state[E_NEXT_DECISION]:
        advantage = preview_advantage(data, law_data, law_state[I_POSITION], motor_speed, gear, soc, lam, demand)
    return ecms_step(state, data, time_s, demand, motor_speed, gear, soc, lam, advantage)
