"""The plant's per-step physics, compiled (numba): the one implementation of what
phev_plant_sim.plant documents (driver, gearbox, engine, motor, battery, wheels,
longitudinal dynamics, energy ledger, limp-home rule).

Kernels work on three float64 arrays:
- ``data``: vehicle and plant constants at the P_* slots and the component maps
  (phev_core.compiled tables), built once by ``plant_data``;
- ``road``: the trip as replayed, speed reference and acceleration per step and the
  grade on its distance grid (``road_data``);
- ``state``: everything that changes, at the S_* slots (``Plant`` in plant.py reads
  and names them), the energy ledger at S_LEDGER + L_*.

``plant_step`` is one 10 ms step; ``plant_reset`` the state at step 0.
"""

import math

import numpy as np
from numba import types

from phev_core.compiled import (CONTROLLER_SIGNATURE, FlatData, cell_current, compiled, compiled_with, pack_power,
                                pack_table2, table1, table2)

GRAVITY = 9.81
# Lower heating value of the fuel the engine map was measured with (ADVISOR FC_SI95: 42.6 kJ/g)
FUEL_LHV_J_PER_KG = 42.6e6
MAX_GEARS = 8

FAULT_COMMAND_NOT_FINITE = 1
FAULT_COMMAND_CLIPPED = 2
FAULT_COMMAND_STALE = 4
FAULT_COMMAND_TIMEOUT = 8
FAULT_BATTERY_LIMIT = 16
FAULT_SPEED_SHORTFALL = 32

# --- data slots ----------------------------------------------------------------------
(P_DT, P_MASS, P_EQUIVALENT_MASS, P_WHEEL_RADIUS, P_DRAG, P_ROLLING, P_FINAL_RATIO, P_FINAL_EFFICIENCY,
 P_GEARS, P_BASE_AUX, P_DRIVER_KP, P_DRIVER_KI, P_INTEGRAL_LIMIT, P_UPSHIFT, P_DOWNSHIFT, P_KICKDOWN,
 P_SHORTFALL_TOLERANCE, P_HAS_EXTRA_AUX, P_EXTRA_START, P_EXTRA_END, P_EXTRA_POWER, P_IDLE_SPEED,
 P_ENGINE_MIN_SPEED, P_ENGINE_MAX_SPEED, P_TORQUE_LAG, P_START_FUEL, P_MOTOR_MAX_SPEED, P_SPIN_A, P_SPIN_B,
 P_CELLS, P_RESISTANCE, P_CAPACITY_C, P_CURRENT_MIN, P_CURRENT_MAX, P_SOC_MIN, P_SOC_MAX, P_INITIAL_SOC,
 P_FUEL_MAP, P_ENGINE_MAX_TORQUE, P_LOSS_MAP, P_MOTOR_MAX_TORQUE, P_MOTOR_MIN_TORQUE, P_OCV,
 P_GEAR_RATIO) = range(44)
P_GEAR_EFFICIENCY = P_GEAR_RATIO + MAX_GEARS
P_SLOTS = P_GEAR_EFFICIENCY + MAX_GEARS

# --- state slots ---------------------------------------------------------------------
(S_K, S_POSITION, S_SPEED, S_SOC, S_GEAR, S_ENGINE_ON, S_ENGINE_TORQUE, S_DRIVER_INTEGRAL, S_HAS_VALID,
 S_VALID_ON, S_VALID_ENGINE, S_VALID_MOTOR, S_FUEL_USED, S_AH_THROUGHPUT, S_ENGINE_STARTS, S_FAULT_COUNT,
 S_FAULT_STEPS, S_SHORTFALL_STEPS, S_FAULT_FLAGS, S_SQUARED_SPEED_ERROR, S_ELECTRIC_ENERGY, S_LAST_CURRENT,
 S_LAST_VOLTAGE, S_LAST_POWER, S_LAST_MOTOR_TORQUE, S_LAST_BRAKE, S_LAST_FUEL_RATE, S_LAST_ACCELERATION,
 S_DEMAND, S_KICKED_DOWN, S_GRADE, S_AUX, S_SPEED_REFERENCE, S_ENGINE_SPEED, S_MOTOR_SPEED, S_STEPS,
 S_LATITUDE, S_LONGITUDE, S_LEDGER) = range(39)
# energy ledger entries (EnergyLedger's fields, in its order): the balance, then the fuel's
# chemical energy by what the engine was doing (they sum to fuel_chemical) and its work
LEDGER_FIELDS = ('fuel_chemical', 'battery_chemical', 'engine_loss', 'battery_resistive_loss', 'aux_and_converter',
                 'motor_loss', 'clutch_loss', 'gearbox_loss', 'final_drive_loss', 'brake_dissipation', 'aero_loss',
                 'rolling_loss', 'climbing_work', 'kinetic_change', 'fuel_standstill', 'fuel_charging',
                 'fuel_engine_only', 'fuel_assist', 'fuel_starts', 'engine_work')
(L_FUEL_CHEMICAL, L_BATTERY_CHEMICAL, L_ENGINE_LOSS, L_BATTERY_RESISTIVE_LOSS, L_AUX_AND_CONVERTER, L_MOTOR_LOSS,
 L_CLUTCH_LOSS, L_GEARBOX_LOSS, L_FINAL_DRIVE_LOSS, L_BRAKE_DISSIPATION, L_AERO_LOSS, L_ROLLING_LOSS,
 L_CLIMBING_WORK, L_KINETIC_CHANGE, L_FUEL_STANDSTILL, L_FUEL_CHARGING, L_FUEL_ENGINE_ONLY, L_FUEL_ASSIST,
 L_FUEL_STARTS, L_ENGINE_WORK) = range(20)
S_SLOTS = S_LEDGER + len(LEDGER_FIELDS)

# --- road layout: [steps, grid_m, grade points, speed.., acceleration.., grade.., latitude..,
# longitude..] (grade and GPS on the same distance grid) --------------------------------------
R_STEPS, R_GRID, R_GRADES, R_SPEED = 0, 1, 2, 3


def plant_data(vehicle, config, engine, motor, battery):
    """The constants and maps of one vehicle and plant configuration, for the kernels."""
    if vehicle.gear_count > MAX_GEARS:
        raise ValueError(f"at most {MAX_GEARS} gears are supported, the vehicle has {vehicle.gear_count}")
    flat = FlatData(P_SLOTS)
    v = vehicle
    for slot, value in ((P_DT, config.dt), (P_MASS, v.mass), (P_EQUIVALENT_MASS, v.equivalent_mass),
                        (P_WHEEL_RADIUS, v.wheel_radius),
                        (P_DRAG, 0.5 * v.air_density * v.drag_coefficient * v.frontal_area),
                        (P_ROLLING, v.rolling_resistance), (P_FINAL_RATIO, v.final_drive_ratio),
                        (P_FINAL_EFFICIENCY, v.final_drive_efficiency), (P_GEARS, v.gear_count),
                        (P_BASE_AUX, v.auxiliary_battery_power()), (P_DRIVER_KP, config.driver_kp),
                        (P_DRIVER_KI, config.driver_ki), (P_INTEGRAL_LIMIT, config.driver_integral_limit),
                        (P_UPSHIFT, config.upshift_speed), (P_DOWNSHIFT, config.downshift_speed),
                        (P_KICKDOWN, config.kickdown_speed), (P_SHORTFALL_TOLERANCE, config.shortfall_tolerance_nm),
                        (P_IDLE_SPEED, engine.idle_speed), (P_ENGINE_MIN_SPEED, engine.min_speed),
                        (P_ENGINE_MAX_SPEED, engine.max_speed), (P_TORQUE_LAG, engine.torque_lag_s),
                        (P_START_FUEL, engine.start_fuel_kg), (P_MOTOR_MAX_SPEED, motor.max_speed),
                        (P_SPIN_A, motor.spin_a), (P_SPIN_B, motor.spin_b), (P_CELLS, battery.cells),
                        (P_RESISTANCE, battery.resistance), (P_CAPACITY_C, battery.capacity_c),
                        (P_CURRENT_MIN, battery.current_min), (P_CURRENT_MAX, battery.current_max),
                        (P_SOC_MIN, battery.soc_min), (P_SOC_MAX, battery.soc_max),
                        (P_INITIAL_SOC, config.initial_soc)):
        flat.set(slot, value)
    if config.extra_aux is None:
        for slot in (P_HAS_EXTRA_AUX, P_EXTRA_START, P_EXTRA_END, P_EXTRA_POWER):
            flat.set(slot, 0.0)
    else:
        start, end, power = config.extra_aux
        flat.set(P_HAS_EXTRA_AUX, 1.0)
        flat.set(P_EXTRA_START, start)
        flat.set(P_EXTRA_END, end)
        flat.set(P_EXTRA_POWER, v.auxiliary_battery_power(power))
    for g in range(MAX_GEARS):
        flat.set(P_GEAR_RATIO + g, v.gear_ratios[g] if g < v.gear_count else 0.0)
        flat.set(P_GEAR_EFFICIENCY + g, v.gear_efficiencies[g] if g < v.gear_count else 0.0)
    fuel, loss = engine.fuel_map, motor.loss_map
    flat.table(P_FUEL_MAP, pack_table2(fuel.u_array, fuel.v_array, fuel.z_array))
    flat.table(P_ENGINE_MAX_TORQUE, engine.max_torque_curve.packed)
    flat.table(P_LOSS_MAP, pack_table2(loss.u_array, loss.v_array, loss.z_array))
    flat.table(P_MOTOR_MAX_TORQUE, motor.max_torque_curve.packed)
    flat.table(P_MOTOR_MIN_TORQUE, motor.min_torque_curve.packed)
    flat.table(P_OCV, battery.ocv_curve.packed)
    return flat.array()


def road_data(reference, road):
    """The replayed trip (phev_core.road SpeedReference and GradeProfile) as one array."""
    return np.concatenate(([reference.steps, road.grid_m, len(road.grade)], reference.speed,
                           reference.acceleration, road.grade, road.latitude, road.longitude))


# --- component look-ups ----------------------------------------------------------------
@compiled
def engine_max_torque(data, speed):
    if speed < data[P_ENGINE_MIN_SPEED] or speed > data[P_ENGINE_MAX_SPEED]:
        return 0.0
    return table1(data, int(data[P_ENGINE_MAX_TORQUE]), speed)


@compiled
def motor_max_torque(data, speed):
    return 0.0 if speed > data[P_MOTOR_MAX_SPEED] else table1(data, int(data[P_MOTOR_MAX_TORQUE]), speed)


@compiled
def motor_min_torque(data, speed):
    return 0.0 if speed > data[P_MOTOR_MAX_SPEED] else table1(data, int(data[P_MOTOR_MIN_TORQUE]), speed)


@compiled
def motor_electric_power(data, speed, torque):
    """With the inverter active (any torque, zero included)."""
    return torque * speed + table2(data, int(data[P_LOSS_MAP]), speed, torque)


@compiled
def spin_drag_torque(data, speed):
    return data[P_SPIN_A] + data[P_SPIN_B] * speed if speed > 0.0 else 0.0


@compiled
def reference_speed(road, k):
    return road[R_SPEED + k]


@compiled
def reference_acceleration(road, k):
    return road[R_SPEED + int(road[R_STEPS]) + k]


@compiled
def _on_road_grid(road, base, position):
    """The road table at ``base`` (R_GRADES values on the R_GRID distance grid) at a
    distance along the trip: linear between grid points, held beyond the ends."""
    grid, last = road[R_GRID], int(road[R_GRADES]) - 1
    index = int(position / grid)
    if index < 0:
        return road[base]
    if index >= last:
        return road[base + last]
    w = position / grid - index
    return road[base + index] + w * (road[base + index + 1] - road[base + index])


@compiled
def grade_at(road, position):
    """Road slope [rad] at a distance along the route (held beyond the ends)."""
    return _on_road_grid(road, R_SPEED + 2 * int(road[R_STEPS]), position)


@compiled
def gps_at(road, position):
    """The replayed trip's GPS fix (latitude, longitude in degrees) at a distance along it
    (the tables after the grade's, on its grid)."""
    points = int(road[R_GRADES])
    base = R_SPEED + 2 * int(road[R_STEPS]) + points
    return _on_road_grid(road, base, position), _on_road_grid(road, base + points, position)


# --- driver and gearbox: evaluated for the state at step k ------------------------------
@compiled
def _update_gear(state, data):
    """Shift schedule on engine speed with hysteresis, plus kick-down: shift down when the
    demand exceeds what engine and motor can give in this gear and the lower gear keeps
    the engine below the kick-down speed (the controller does not choose gears)."""
    motor_speed = state[S_SPEED] / data[P_WHEEL_RADIUS] * data[P_FINAL_RATIO]
    gear = int(state[S_GEAR])
    ratio = data[P_GEAR_RATIO + gear - 1]
    engine_speed = motor_speed * ratio
    kickdown = False
    if gear > 1 and state[S_DEMAND] > 0.0 and motor_speed * data[P_GEAR_RATIO + gear - 2] < data[P_KICKDOWN]:
        motor_max = motor_max_torque(data, motor_speed) if state[S_SOC] > data[P_SOC_MIN] else 0.0
        capability = data[P_FINAL_EFFICIENCY] * data[P_FINAL_RATIO] * (
            motor_max + data[P_GEAR_EFFICIENCY + gear - 1] * ratio * engine_max_torque(data, engine_speed))
        kickdown = state[S_DEMAND] > capability
    if kickdown or (gear > 1 and engine_speed < data[P_DOWNSHIFT]):
        gear -= 1
    elif gear < data[P_GEARS] and engine_speed > data[P_UPSHIFT] and state[S_KICKED_DOWN] == 0.0:
        gear += 1
    state[S_KICKED_DOWN] = 1.0 if kickdown else 0.0
    state[S_GEAR] = gear


@compiled
def _update_demand(state, data, road):
    steps = int(road[R_STEPS])
    k = min(int(state[S_K]), steps - 1)
    v_ref, a_ref = reference_speed(road, k), reference_acceleration(road, k)
    grade = grade_at(road, state[S_POSITION])
    speed = state[S_SPEED]
    mass = data[P_MASS]
    rolling = mass * GRAVITY * data[P_ROLLING] * math.cos(grade) if v_ref > 0.0 or speed > 0.0 else 0.0
    feed_forward = data[P_WHEEL_RADIUS] * (data[P_DRAG] * v_ref * v_ref + rolling + mass * GRAVITY * math.sin(grade)
                                           + data[P_EQUIVALENT_MASS] * a_ref)
    error = v_ref - speed
    state[S_DEMAND] = feed_forward + data[P_DRIVER_KP] * error + state[S_DRIVER_INTEGRAL]
    state[S_GRADE] = grade


@compiled
def _update_observation(state, data, road):
    """The derived figures a PlantState reports for step k."""
    steps = int(road[R_STEPS])
    state[S_SPEED_REFERENCE] = reference_speed(road, min(int(state[S_K]), steps - 1))
    state[S_LATITUDE], state[S_LONGITUDE] = gps_at(road, state[S_POSITION])
    wheel_speed = state[S_SPEED] / data[P_WHEEL_RADIUS]
    state[S_MOTOR_SPEED] = wheel_speed * data[P_FINAL_RATIO]
    if state[S_ENGINE_ON] == 0.0:
        state[S_ENGINE_SPEED] = 0.0
    else:
        state[S_ENGINE_SPEED] = max(wheel_speed * data[P_FINAL_RATIO] * data[P_GEAR_RATIO + int(state[S_GEAR]) - 1],
                                    data[P_IDLE_SPEED])


@compiled
def plant_reset(state, data, road):
    """The state at step 0: standing or moving at the reference's first speed, engine off."""
    state[:] = 0.0
    state[S_STEPS] = road[R_STEPS]
    state[S_SPEED] = reference_speed(road, 0)
    state[S_SOC] = data[P_INITIAL_SOC]
    state[S_GEAR] = 1.0
    state[S_AUX] = data[P_BASE_AUX]
    cells = data[P_CELLS]
    state[S_LAST_VOLTAGE] = cells * table1(data, int(data[P_OCV]), state[S_SOC])
    _update_gear(state, data)
    _update_demand(state, data, road)
    _update_observation(state, data, road)


# --- one integration step ----------------------------------------------------------------
@compiled
def limp_home_motor_torque(state, data):
    """Engine off, the motor meeting the driver's demand (clipped by the step)."""
    demand, eta_f = state[S_DEMAND], data[P_FINAL_EFFICIENCY]
    return demand / (data[P_FINAL_RATIO] * (eta_f if demand >= 0 else 1.0 / eta_f))


@compiled
def _torque_for_power(data, motor_speed, torque, power):
    """Motor torque between 0 and ``torque`` whose electric power is ``power`` (bisection)."""
    low, high = 0.0, torque
    p_zero = motor_electric_power(data, motor_speed, 0.0)
    p_torque = motor_electric_power(data, motor_speed, torque)
    if (p_zero - power) * (p_torque - power) > 0.0:
        return 0.0 if abs(p_zero - power) < abs(p_torque - power) else torque
    for _ in range(30):
        middle = 0.5 * (low + high)
        if (motor_electric_power(data, motor_speed, middle) - power) * (p_zero - power) > 0.0:
            low = middle
        else:
            high = middle
    # the end of the bracket that keeps the battery inside its limit
    return high


@compiled
def _popcount(flags):
    count = 0
    while flags:
        count += flags & 1
        flags >>= 1
    return count


@compiled
def _command(state, has_command, engine_on_command, engine_torque_command, motor_torque_command, data):
    """The command this step applies, and its fault bits: the limp-home rule replaces a
    missing or non-finite command by the last valid one (or, before any, engine off and the
    motor meeting the demand); a valid one is kept as the last valid."""
    if not has_command or not (math.isfinite(engine_torque_command) and math.isfinite(motor_torque_command)):
        flags = FAULT_COMMAND_NOT_FINITE if has_command else 0
        if state[S_HAS_VALID] != 0.0:
            return (state[S_VALID_ON] != 0.0, state[S_VALID_ENGINE], state[S_VALID_MOTOR]), flags
        return (False, 0.0, limp_home_motor_torque(state, data)), flags
    state[S_HAS_VALID] = 1.0
    state[S_VALID_ON] = 1.0 if engine_on_command else 0.0
    state[S_VALID_ENGINE] = engine_torque_command
    state[S_VALID_MOTOR] = motor_torque_command
    return (engine_on_command, engine_torque_command, motor_torque_command), 0


@compiled
def _engine(state, data, command_on, command_engine, motor_speed, gear, dt):
    """Engine: start/stop, clutch, torque lag within full load, fuel from the map. Returns
    (running, starting, clutch closed, engine speed, engine torque, fuel rate kg/s, the
    engine speed the gear asks for, fault bits)."""
    flags = 0
    ratio = data[P_GEAR_RATIO + gear - 1]
    idle = data[P_IDLE_SPEED]
    starting = command_on and state[S_ENGINE_ON] == 0.0
    if starting:
        state[S_ENGINE_STARTS] += 1.0
    engine_running = bool(command_on)
    state[S_ENGINE_ON] = 1.0 if engine_running else 0.0
    gear_engine_speed = motor_speed * ratio
    # the clutch transmits when the engine runs: closed at or above idle in gear, slipping
    # in first gear below it (a launch: the engine holds idle speed, the slip is lost as heat)
    clutch_closed = engine_running and (gear_engine_speed >= idle or gear == 1)
    if clutch_closed:
        engine_speed = max(gear_engine_speed, idle)
        limit = engine_max_torque(data, engine_speed)
        target = command_engine
        if target < 0.0 or target > limit:
            flags |= FAULT_COMMAND_CLIPPED
            target = min(max(target, 0.0), limit)
        lag = data[P_TORQUE_LAG]
        torque = state[S_ENGINE_TORQUE] + (target - state[S_ENGINE_TORQUE]) * (dt / (lag + dt))
        state[S_ENGINE_TORQUE] = min(torque, limit)
    else:
        engine_speed = idle if engine_running else 0.0
        state[S_ENGINE_TORQUE] = 0.0
    engine_torque = state[S_ENGINE_TORQUE]
    fuel_rate = table2(data, int(data[P_FUEL_MAP]), engine_speed, engine_torque) if engine_running else 0.0
    if starting:
        fuel_rate += data[P_START_FUEL] / dt     # the restart's fuel, burnt within this step
    return engine_running, starting, clutch_closed, engine_speed, engine_torque, fuel_rate, gear_engine_speed, flags


@compiled
def _motor_and_battery(state, data, command_motor, motor_speed, aux):
    """Motor and battery: torque within the motor's limits, battery power within Eq. 7 and
    the SoC limits (the motor torque is reduced until it is), cell current. Returns (motor
    torque, motor electric power, OCV, cell current, battery power, fault bits)."""
    flags = 0
    motor_torque = command_motor
    t_min, t_max = motor_min_torque(data, motor_speed), motor_max_torque(data, motor_speed)
    if motor_torque < t_min or motor_torque > t_max:
        flags |= FAULT_COMMAND_CLIPPED
        motor_torque = min(max(motor_torque, t_min), t_max)
    cells, resistance = data[P_CELLS], data[P_RESISTANCE]
    soc = state[S_SOC]
    ocv = table1(data, int(data[P_OCV]), soc)
    current_max = data[P_CURRENT_MAX]
    i_peak = min(current_max, ocv / (2.0 * resistance))
    p_low, p_high = pack_power(ocv, data[P_CURRENT_MIN], cells, resistance), pack_power(ocv, i_peak, cells, resistance)
    if soc <= data[P_SOC_MIN]:
        p_high = min(p_high, aux)            # the motor may not discharge; aux stays supplied
    if soc >= data[P_SOC_MAX]:
        p_low = max(p_low, 0.0)              # no charging above the upper SoC limit
    if motor_torque == 0.0:
        # a zero torque command idles the inverter: no draw, the spin loss drags the shaft
        motor_torque, p_motor = -spin_drag_torque(data, motor_speed), 0.0
    else:
        p_motor = motor_electric_power(data, motor_speed, motor_torque)
    p_battery = p_motor + aux
    if p_battery > p_high or p_battery < p_low:
        flags |= FAULT_BATTERY_LIMIT
        allowed = (p_high if p_battery > p_high else p_low) - aux
        if p_battery > p_high and motor_electric_power(data, motor_speed, 0.0) > allowed:
            # even zero torque draws more than the battery may give (at soc_min): the
            # inverter idles, and the spin loss is a drag on the driveline, not a draw
            motor_torque, p_motor = -spin_drag_torque(data, motor_speed), 0.0
        else:
            motor_torque = _torque_for_power(data, motor_speed, motor_torque, allowed)
            p_motor = motor_electric_power(data, motor_speed, motor_torque)
        p_battery = p_motor + aux
    current = cell_current(ocv, p_battery, cells, resistance)
    if current != current:       # only at the cells' maximum-power point; cap there
        current = min(current_max, ocv / (2.0 * resistance))
    current = min(max(current, data[P_CURRENT_MIN]), current_max)
    p_battery = pack_power(ocv, current, cells, resistance)
    return motor_torque, p_motor, ocv, current, p_battery, flags


@compiled
def _wheels(state, data, motor_torque, engine_torque, clutch_closed, gear):
    """Wheels: Eq. 2 with the sign-dependent final-drive efficiency; friction brakes add
    what a braking demand needs beyond the powertrain; a positive shortfall is flagged.
    Returns (shaft torque, powertrain torque at the wheels, brake torque, wheel torque,
    fault bits)."""
    flags = 0
    ratio, eta_gb = data[P_GEAR_RATIO + gear - 1], data[P_GEAR_EFFICIENCY + gear - 1]
    shaft_torque = motor_torque + (eta_gb * ratio * engine_torque if clutch_closed else 0.0)
    eta_f = data[P_FINAL_EFFICIENCY] if shaft_torque >= 0.0 else 1.0 / data[P_FINAL_EFFICIENCY]
    final_ratio = data[P_FINAL_RATIO]
    powertrain_torque = eta_f * final_ratio * shaft_torque
    demand = state[S_DEMAND]
    brake = powertrain_torque - demand if demand < 0.0 and powertrain_torque > demand else 0.0
    if demand > 0.0 and powertrain_torque < demand - data[P_SHORTFALL_TOLERANCE]:
        flags |= FAULT_SPEED_SHORTFALL
        state[S_SHORTFALL_STEPS] += 1.0
    return shaft_torque, powertrain_torque, brake, powertrain_torque - brake, flags


@compiled
def _vehicle(state, data, wheel_torque, v0, dt):
    """m_e dv/dt = F_wheel - F_aero - F_roll - F_grade; the car does not roll backwards.
    Moves the position; returns (speed at the step's end, acceleration, rolling force used,
    climbing force)."""
    grade = state[S_GRADE]
    mass, equivalent_mass, drag = data[P_MASS], data[P_EQUIVALENT_MASS], data[P_DRAG]
    force = wheel_torque / data[P_WHEEL_RADIUS]
    aero = drag * v0 * v0
    rolling = mass * GRAVITY * data[P_ROLLING] * math.cos(grade)
    climbing = mass * GRAVITY * math.sin(grade)
    resisting = aero + climbing + (rolling if v0 > 0.0 else 0.0)
    if v0 <= 0.0 and force <= resisting + rolling:
        acceleration, v1 = 0.0, 0.0
        rolling_used = 0.0
    else:
        acceleration = (force - resisting) / equivalent_mass
        v1 = v0 + acceleration * dt
        rolling_used = rolling
        if v1 < 0.0:
            v1, acceleration = 0.0, -v0 / dt
    state[S_POSITION] += 0.5 * (v0 + v1) * dt
    return v1, acceleration, rolling_used, climbing


@compiled
def _book_ledger(state, data, dt, v0, v1, fuel_rate, engine_running, starting, clutch_closed, engine_speed,
                 engine_torque, gear_engine_speed, eta_gb, ocv, current, aux, p_motor, motor_torque, motor_speed,
                 shaft_torque, powertrain_torque, wheel_speed, brake, rolling_used, climbing):
    """The energy ledger (drivetrain powers at the step's start speed, road loads at mid
    speed; the force mismatch between the two lands in the ledger's residual), with the
    fuel by what the engine did."""
    cells, resistance, drag, equivalent_mass = data[P_CELLS], data[P_RESISTANCE], data[P_DRAG], data[P_EQUIVALENT_MASS]
    v_mid = 0.5 * (v0 + v1)
    led = S_LEDGER
    state[led + L_FUEL_CHEMICAL] += fuel_rate * FUEL_LHV_J_PER_KG * dt
    state[led + L_ENGINE_LOSS] += (fuel_rate * FUEL_LHV_J_PER_KG - engine_torque * engine_speed) * dt
    state[led + L_BATTERY_CHEMICAL] += cells * ocv * current * dt
    state[led + L_BATTERY_RESISTIVE_LOSS] += cells * resistance * current * current * dt
    state[led + L_AUX_AND_CONVERTER] += aux * dt
    state[led + L_MOTOR_LOSS] += (p_motor - motor_torque * motor_speed) * dt
    if clutch_closed:
        state[led + L_CLUTCH_LOSS] += engine_torque * (engine_speed - gear_engine_speed) * dt
        state[led + L_GEARBOX_LOSS] += (1.0 - eta_gb) * engine_torque * gear_engine_speed * dt
    shaft_power = shaft_torque * motor_speed
    state[led + L_FINAL_DRIVE_LOSS] += (shaft_power - powertrain_torque * wheel_speed) * dt
    state[led + L_BRAKE_DISSIPATION] += brake * wheel_speed * dt
    state[led + L_AERO_LOSS] += drag * v0 * v0 * v_mid * dt
    state[led + L_ROLLING_LOSS] += rolling_used * v_mid * dt
    state[led + L_CLIMBING_WORK] += climbing * v_mid * dt if (v0 > 0.0 or v1 > 0.0) else 0.0
    state[led + L_KINETIC_CHANGE] += 0.5 * equivalent_mass * (v1 * v1 - v0 * v0)
    if engine_running:
        # the fuel by what the engine did: a restart, idling at a stop, charging the battery
        # (the load point shifted up), driving alone, or with the motor assisting
        start_fuel = data[P_START_FUEL] if starting else 0.0
        running = (fuel_rate * dt - start_fuel) * FUEL_LHV_J_PER_KG
        state[led + L_FUEL_STARTS] += start_fuel * FUEL_LHV_J_PER_KG
        if v0 <= 0.0 and v1 <= 0.0:
            state[led + L_FUEL_STANDSTILL] += running
        elif current < 0.0:
            state[led + L_FUEL_CHARGING] += running
        elif p_motor > 0.0 and motor_torque > 0.0:
            state[led + L_FUEL_ASSIST] += running
        else:
            state[led + L_FUEL_ENGINE_ONLY] += running
        state[led + L_ENGINE_WORK] += engine_torque * engine_speed * dt


@compiled
def plant_step(state, data, road, has_command, engine_on_command, engine_torque_command, motor_torque_command,
               extra_faults):
    """Apply the command within every limit and integrate from step k to k+1 (plant.py's
    module docstring states the rules), one component at a time: the command (limp-home
    rule), the engine, the motor and battery, the wheels, the vehicle, the ledger; then the
    battery state, the trip figures and step k+1's driver, gear and demand. ``has_command``
    False: no command arrived. Returns the fault bits of the step."""
    dt = data[P_DT]
    (command_on, command_engine, command_motor), flags = _command(state, has_command, engine_on_command,
                                                                  engine_torque_command, motor_torque_command, data)
    flags |= extra_faults
    k = int(state[S_K])
    # the auxiliary load of this step (Eq. 9), with the disturbance's extra load in its window
    if data[P_HAS_EXTRA_AUX] != 0.0:
        inside = data[P_EXTRA_START] <= k * dt < data[P_EXTRA_END]
        state[S_AUX] = data[P_BASE_AUX] + (data[P_EXTRA_POWER] if inside else 0.0)
    aux = state[S_AUX]
    v0 = state[S_SPEED]
    wheel_speed = v0 / data[P_WHEEL_RADIUS]
    motor_speed = wheel_speed * data[P_FINAL_RATIO]
    gear = int(state[S_GEAR])
    (engine_running, starting, clutch_closed, engine_speed, engine_torque, fuel_rate, gear_engine_speed,
     engine_flags) = _engine(state, data, command_on, command_engine, motor_speed, gear, dt)
    motor_torque, p_motor, ocv, current, p_battery, battery_flags = _motor_and_battery(state, data, command_motor,
                                                                                       motor_speed, aux)
    shaft_torque, powertrain_torque, brake, wheel_torque, wheel_flags = _wheels(state, data, motor_torque,
                                                                                engine_torque, clutch_closed, gear)
    flags |= engine_flags | battery_flags | wheel_flags
    v1, acceleration, rolling_used, climbing = _vehicle(state, data, wheel_torque, v0, dt)
    _book_ledger(state, data, dt, v0, v1, fuel_rate, engine_running, starting, clutch_closed, engine_speed,
                 engine_torque, gear_engine_speed, data[P_GEAR_EFFICIENCY + gear - 1], ocv, current, aux, p_motor,
                 motor_torque, motor_speed, shaft_torque, powertrain_torque, wheel_speed, brake, rolling_used,
                 climbing)

    # battery state and trip figures, then step k+1: driver integral, gear, demand
    cells, resistance = data[P_CELLS], data[P_RESISTANCE]
    state[S_SOC] = state[S_SOC] - current * dt / data[P_CAPACITY_C]
    state[S_AH_THROUGHPUT] += abs(current) * dt / 3600.0
    state[S_ELECTRIC_ENERGY] += p_battery * dt
    state[S_FUEL_USED] += fuel_rate * dt
    steps = int(road[R_STEPS])
    error = reference_speed(road, min(k, steps - 1)) - v0
    state[S_SQUARED_SPEED_ERROR] += error * error
    if flags:
        state[S_FAULT_STEPS] += 1.0
        state[S_FAULT_COUNT] += _popcount(flags)
    state[S_FAULT_FLAGS] = flags
    state[S_LAST_CURRENT] = current
    state[S_LAST_VOLTAGE] = cells * ocv - cells * resistance * current
    state[S_LAST_POWER] = p_battery
    state[S_LAST_MOTOR_TORQUE] = motor_torque
    state[S_LAST_BRAKE] = brake
    state[S_LAST_FUEL_RATE] = fuel_rate
    state[S_LAST_ACCELERATION] = acceleration
    state[S_SPEED] = v1
    k += 1
    state[S_K] = k
    integral = state[S_DRIVER_INTEGRAL] + data[P_DRIVER_KI] * (reference_speed(road, min(k, steps - 1)) - v1) * dt
    limit = data[P_INTEGRAL_LIMIT]
    state[S_DRIVER_INTEGRAL] = min(max(integral, -limit), limit)
    _update_gear(state, data)
    _update_demand(state, data, road)
    _update_observation(state, data, road)
    return flags


# --- the closed loop ------------------------------------------------------------------------
# The PlantState fields (plant.PlantSnapshot, phev_msgs/PlantState) read from state slots,
# and their Python types: the one mapping for snapshots, messages and traces.
SNAPSHOT_SLOTS = {
    'position_m': S_POSITION, 'speed_mps': S_SPEED, 'speed_reference_mps': S_SPEED_REFERENCE,
    'acceleration_mps2': S_LAST_ACCELERATION, 'grade_rad': S_GRADE, 'wheel_torque_demand_nm': S_DEMAND,
    'soc': S_SOC, 'battery_current_a': S_LAST_CURRENT, 'battery_voltage_v': S_LAST_VOLTAGE,
    'battery_power_w': S_LAST_POWER, 'engine_on': S_ENGINE_ON, 'gear': S_GEAR, 'engine_speed_radps': S_ENGINE_SPEED,
    'engine_torque_nm': S_ENGINE_TORQUE, 'motor_speed_radps': S_MOTOR_SPEED, 'motor_torque_nm': S_LAST_MOTOR_TORQUE,
    'brake_torque_nm': S_LAST_BRAKE, 'fuel_rate_kgps': S_LAST_FUEL_RATE, 'fuel_used_kg': S_FUEL_USED,
    'ah_throughput_ah': S_AH_THROUGHPUT, 'engine_starts': S_ENGINE_STARTS, 'fault_flags': S_FAULT_FLAGS,
    'fault_count': S_FAULT_COUNT, 'latitude_deg': S_LATITUDE, 'longitude_deg': S_LONGITUDE}
FIELD_KINDS = {'engine_on': bool, 'gear': int, 'engine_starts': int, 'fault_flags': int, 'fault_count': int}
TRACE_FIELDS = ('time_s', 'position_m', 'speed_mps', 'speed_reference_mps', 'soc', 'battery_current_a',
                'engine_on', 'gear', 'engine_torque_nm', 'motor_torque_nm', 'brake_torque_nm',
                'wheel_torque_demand_nm', 'fuel_rate_kgps', 'fault_flags')
# trace columns: time (-1: k dt), then state slots
_TRACE_SLOTS = np.array([-1 if name == 'time_s' else SNAPSHOT_SLOTS[name] for name in TRACE_FIELDS],
                        dtype=np.int64)
_ARRAY = types.float64[::1]


@compiled_with(types.int64(types.FunctionType(CONTROLLER_SIGNATURE), _ARRAY, _ARRAY, _ARRAY, _ARRAY, _ARRAY, _ARRAY,
                           _ARRAY, types.float64[:, ::1], types.int64[::1], types.int64))
def run_loop(controller, controller_state, controller_data, law_state, law_data, state, data, road, trace,
             trace_slots, trace_every):
    """A whole trip from the current state: ``controller`` (CONTROLLER_SIGNATURE) answers
    every state, the plant integrates; every ``trace_every``-th state (0: none) goes into a
    row of ``trace``. Returns the number of trace rows written."""
    steps = int(road[R_STEPS])
    dt = data[P_DT]
    rows = 0
    while True:
        k = int(state[S_K])
        if trace_every > 0 and k % trace_every == 0 and rows < trace.shape[0]:
            for column in range(trace_slots.size):
                slot = trace_slots[column]
                trace[rows, column] = k * dt if slot < 0 else state[slot]
            rows += 1
        if k >= steps - 1:
            return rows
        engine_on, engine_torque, motor_torque = controller(
            controller_state, controller_data, law_state, law_data, k * dt, state[S_POSITION], state[S_LATITUDE],
            state[S_LONGITUDE], state[S_DEMAND], state[S_MOTOR_SPEED], int(state[S_GEAR]), state[S_SOC])
        plant_step(state, data, road, True, engine_on, engine_torque, motor_torque, 0)


# The columns of ``run_recorded``'s record: every PlantState field's slot, then the command
# answering that state and the equivalence factor the controller used for it.
RECORD_SLOTS = np.array(list(SNAPSHOT_SLOTS.values()), dtype=np.int64)
RECORD_COMMAND = RECORD_SLOTS.size          # engine_on, engine torque, motor torque, lambda
RECORD_COLUMNS = RECORD_COMMAND + 4


@compiled_with(types.int64(types.FunctionType(CONTROLLER_SIGNATURE), _ARRAY, _ARRAY, _ARRAY, _ARRAY, _ARRAY, _ARRAY,
                           _ARRAY, types.float64[:, ::1], types.int64[::1], types.int64, types.int64, types.int64))
def run_recorded(controller, controller_state, controller_data, law_state, law_data, state, data, road, record,
                 record_slots, lambda_slot, dt_ns, stop_ns):
    """The closed loop of the nodes in lockstep, recording what they publish: state k
    (row k of ``record``: the slots ``record_slots``), then the controller's answer to it
    (with ``controller_state[lambda_slot]`` after the call), then the plant steps to k+1.
    Time is the state's stamp as the ECMS node reads it from the message, sec + nanosec
    1e-9 of k dt_ns, so both engines give the controller the same double. The last state
    is answered too (the node answers it; the plant then stops). A record of 0 rows: the
    same loop recording nothing (the figures only, e.g. the oracle's search). Stops before answering
    the first state stamped at or after ``stop_ns`` (>= 0; -1: none), e.g. to re-plan.
    Returns the step it stopped at (the trip's last step when it ran to the end)."""
    steps = int(road[R_STEPS])
    columns = record_slots.size
    recording = record.shape[0] > 0
    while True:
        k = int(state[S_K])
        stamp = k * dt_ns
        if stop_ns >= 0 and stamp >= stop_ns:
            return k
        if recording:
            for column in range(columns):
                record[k, column] = state[record_slots[column]]
        sec = stamp // 1_000_000_000
        time_s = float(sec) + float(stamp - sec * 1_000_000_000) * 1e-9
        engine_on, engine_torque, motor_torque = controller(
            controller_state, controller_data, law_state, law_data, time_s, state[S_POSITION], state[S_LATITUDE],
            state[S_LONGITUDE], state[S_DEMAND], state[S_MOTOR_SPEED], int(state[S_GEAR]), state[S_SOC])
        if recording:
            record[k, columns] = 1.0 if engine_on else 0.0
            record[k, columns + 1] = engine_torque
            record[k, columns + 2] = motor_torque
            record[k, columns + 3] = controller_state[lambda_slot]
        if k >= steps - 1:
            return k
        plant_step(state, data, road, True, engine_on, engine_torque, motor_torque, 0)
