"""The quasi-static powertrain model of the paper's Sec. 2 (Eqs. 1-11, Eq. 16).

Post-transmission parallel hybrid: the motor drives the front axle through the final
drive only, the engine through a clutch, the 5-speed gearbox and the final drive.
The speed-dependent coefficients are fitted by least squares to the plant's maps
(phev_core.components), as the paper does from Autonomie's maps (Fig. 2):

- fuel rate per engine speed: convex piecewise affine in torque, the lower convex envelope
  of the map from idle (0 N m) to full load, mdot = max_k (s_k(w) T + o_k(w)); Eq. 4's
  single affine piece is 11 % low at full load (enrichment) and the ECMS then runs the
  engine at full load. Between map speeds the two neighbouring rows are interpolated
  linearly, which keeps the function convex in T at every speed.
- motor electric power per speed:  P = d0 T^2 + d1 T + d3 |T| + d2   (Eq. 3 plus d3 |T|)
- cell open-circuit voltage affine in SoC:              Voc = a0 x + a1          (Eq. 8)
- simplified model, SoC rate per speed: xdot = b0 T^2 + b1 T + b3 |T| + b2 (Eq. 16 plus b3 |T|)

The |T| terms (d3 >= 0, b3 <= 0) are ours: the inverter's conduction loss grows with |T|
(phev_core.components.MotorLossModel, k3 |T|), and a single quadratic through it over the
full torque range overstates the power at light load by a constant 0.5-0.6 kW (3/16 of
k3 T_max, the least-squares error of a parabola through |T|). Every second of standstill
or engine-only driving was booked as that drain: the model's net SoC drop along the
plant's own trajectories was 1-21 % above the plant's (docs/architecture.md, "Model vs
plant"). With d3 the power is the max of two quadratics that meet at T = 0 (still convex,
so the convex programs keep it as an epigraph, and each branch is a quadratic the ECMS
solves in closed form). ``conduction_term=False`` fits Eq. 3 and Eq. 16 as printed (d3 =
b3 = 0), the paper's model.

Everything is vectorised over numpy arrays (the planner evaluates whole routes);
``ScalarModel`` is the plain-float fast path for 100 Hz use.
"""

from dataclasses import dataclass

import numpy as np

from phev_core.components import Battery, Engine, Motor, Table1D, battery_power_limits, cell_current_many

GRAVITY = 9.81
# a car's usual braking to a stop, for stop_recovery_soc: the 25 stops from above 5 m/s of the
# real routes' training trips brake at 0.94 m/s^2 (median; 0.69..1.24 from the 10th to the
# 90th percentile) from the speed the braking starts at to standstill; a stop from 15 m/s
# returns 0.0044 / 0.0050 SoC at 0.5 / 1.5 m/s^2 (0.0050 at 1)
STOP_DECELERATION_MPS2 = 1.0
# Fuel: EN 228 petrol density at 15 C (kg/l), used to turn EUR/l into EUR/kg.
FUEL_DENSITY_KG_PER_L = 0.745
FUEL_PRICE_EUR_PER_L = 1.75
ELECTRICITY_PRICE_EUR_PER_KWH = 0.12
FUEL_PRICE_EUR_PER_KG = FUEL_PRICE_EUR_PER_L / FUEL_DENSITY_KG_PER_L


def energy_cost_eur(fuel_kg, battery_energy_j):
    """The energy cost of a trip: fuel at its price plus the battery's net terminal energy
    (discharged minus charged) at the electricity price (negative energy is a credit)."""
    return fuel_kg * FUEL_PRICE_EUR_PER_KG + battery_energy_j / 3.6e6 * ELECTRICITY_PRICE_EUR_PER_KWH


def component_models(vehicle):
    """The map-based components of ``vehicle`` with the plant's completion rules."""
    return (Engine(vehicle, idle_speed=vehicle.engine_idle_speed, torque_lag_s=vehicle.engine_torque_lag),
            Motor(vehicle, max_speed=vehicle.motor_max_speed),
            Battery(vehicle))


# Vertices of the fuel map's convex envelope are merged while the envelope stays within
# this relative error of the map (fewer pieces for the programs; the error is printed).
FUEL_MERGE_TOLERANCE = 0.01


def convex_envelope(torque, fuel, tolerance=FUEL_MERGE_TOLERANCE):
    """Lower convex envelope of the points (torque, fuel), sorted by torque. Returns the
    indices of its vertices (the points where the map is convex), and those vertices
    after dropping some (smallest added error first) while every vertex stays within
    ``tolerance`` (relative) of the merged envelope. Dropping a vertex of a convex chain
    keeps it convex."""
    hull = []
    for i in range(len(torque)):
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            cross = (torque[b] - torque[a]) * (fuel[i] - fuel[a]) - (fuel[b] - fuel[a]) * (torque[i] - torque[a])
            if cross > 0.0:
                break
            hull.pop()          # b lies on or above the chord a-i
        hull.append(i)

    convex_points = list(hull)      # where the map is convex in torque (on its envelope)

    def worst(vertices):
        envelope = np.interp(torque[convex_points], torque[vertices], fuel[vertices])
        return float(np.max(np.abs(envelope / fuel[convex_points] - 1.0)))

    while len(hull) > 2:
        trials = [(worst(hull[:j] + hull[j + 1:]), j) for j in range(1, len(hull) - 1)]
        error, j = min(trials)
        if error > tolerance:
            break
        hull.pop(j)
    return convex_points, hull


def envelope_pieces(torque, fuel, vertices, pieces):
    """Slopes and offsets of the envelope's segments, padded to ``pieces`` by repeating
    the last one (a repeated piece does not change the max)."""
    t, f = torque[vertices], fuel[vertices]
    slopes = np.diff(f) / np.diff(t)
    offsets = f[:-1] - slopes * t[:-1]
    pad = pieces - len(slopes)
    return np.concatenate((slopes, np.full(pad, slopes[-1]))), np.concatenate((offsets, np.full(pad, offsets[-1])))


@dataclass(frozen=True)
class FuelRowFit:
    """The fuel fit at one map speed: largest error where the map is convex in torque
    (on its envelope), and the largest gap where it is not (the envelope lies below)."""

    speed: float
    pieces: int
    max_relative_error: float
    concave_points: tuple            # (torque, relative gap of the envelope below the map)


@dataclass(frozen=True)
class FitReport:
    """Root-mean-square and largest errors of each least-squares fit, in SI units."""

    fuel_rms_kgps: float
    fuel_max_kgps: float
    fuel_rms_relative: float
    fuel_rows: tuple
    motor_rms_w: float
    motor_max_w: float
    ocv_rms_v: float
    ocv_max_v: float
    soc_rate_rms: float
    soc_rate_max: float


class QuasiStaticModel:
    """Eqs. 1-11 and 16 with coefficients fitted to a vehicle's maps."""

    def __init__(self, vehicle, engine_speed, fuel_slopes, fuel_offsets, motor_speed, d0, d1, d2, d3, a0, a1,
                 b0, b1, b2, b3, engine_max_torque, motor_max_torque, motor_min_torque, start_fuel_kg, report):
        self.vehicle = vehicle
        # fuel pieces per map speed: (speeds, pieces) arrays of slope [kg/s/N m] and offset [kg/s]
        self.engine_speed, self.fuel_slopes, self.fuel_offsets = engine_speed, fuel_slopes, fuel_offsets
        # per map speed: the envelope's distinct pieces in torque order and the torques where
        # it changes piece (its kinks)
        self.fuel_row_pieces, self.fuel_row_kinks = [], []
        for slopes, offsets in zip(fuel_slopes.tolist(), fuel_offsets.tolist()):
            pieces = [(slopes[0], offsets[0])]
            for piece in zip(slopes[1:], offsets[1:]):
                if piece[0] > pieces[-1][0]:
                    pieces.append(piece)          # (padding repeats the last piece)
            self.fuel_row_pieces.append(pieces)
            self.fuel_row_kinks.append([(o0 - o1) / (s1 - s0) for (s0, o0), (s1, o1) in zip(pieces, pieces[1:])])
        self.start_fuel_kg = start_fuel_kg
        self.motor_speed, self.d0, self.d1, self.d2, self.d3 = motor_speed, d0, d1, d2, d3
        self.a0, self.a1 = a0, a1
        self.b0, self.b1, self.b2, self.b3 = b0, b1, b2, b3
        self.engine_max_torque_table = engine_max_torque
        self.motor_max_torque_table = motor_max_torque
        self.motor_min_torque_table = motor_min_torque
        self.report = report
        self.gear_ratios = np.asarray(vehicle.gear_ratios)
        self.gear_efficiencies = np.asarray(vehicle.gear_efficiencies)
        self._stop_recovery = None           # stop_recovery_table, computed on first use

    # --- Eq. 1 and kinematics ---------------------------------------------------------
    def wheel_torque_demand(self, speed, acceleration, grade):
        """T_d of Eq. 1 [N m] for speed [m/s], acceleration [m/s^2], road slope [rad]."""
        v = self.vehicle
        speed, acceleration, grade = (np.asarray(a, float) for a in (speed, acceleration, grade))
        force = (0.5 * v.air_density * v.drag_coefficient * v.frontal_area * speed ** 2
                 + v.mass * GRAVITY * (v.rolling_resistance * np.cos(grade) + np.sin(grade))
                 + v.equivalent_mass * acceleration)
        return v.wheel_radius * force

    # --- Eqs. 2-7 -------------------------------------------------------------------
    def final_drive_efficiency(self, wheel_torque):
        eta = self.vehicle.final_drive_efficiency
        return np.where(np.asarray(wheel_torque) >= 0, eta, 1.0 / eta)

    def motor_torque_for(self, wheel_torque, engine_torque, gear):
        """T_em that meets T_d with engine torque T_ice in ``gear`` and no friction brake (Eq. 2)."""
        eta_f = self.final_drive_efficiency(wheel_torque)
        g = np.asarray(gear) - 1
        return (np.asarray(wheel_torque) / (eta_f * self.vehicle.final_drive_ratio)
                - self.gear_efficiencies[g] * self.gear_ratios[g] * np.asarray(engine_torque))

    def _fuel_rows(self, engine_speed):
        """Neighbouring map rows and the weight of the upper one, clamped to the map."""
        speeds = self.engine_speed
        w = np.clip(np.asarray(engine_speed, float), speeds[0], speeds[-1])
        row = np.clip(np.searchsorted(speeds, w, side='right') - 1, 0, len(speeds) - 2)
        return row, (w - speeds[row]) / (speeds[row + 1] - speeds[row])

    def fuel_rate(self, engine_speed, engine_torque, engine_on=1.0):
        """Fuel mass rate [kg/s]: the rows' envelopes max_k (s_k T + o_k), interpolated in speed."""
        torque = np.asarray(engine_torque, float)
        row, weight = self._fuel_rows(engine_speed)
        row, weight, torque = np.broadcast_arrays(row, weight, torque)
        low = np.max(self.fuel_slopes[row] * torque[..., None] + self.fuel_offsets[row], axis=-1)
        high = np.max(self.fuel_slopes[row + 1] * torque[..., None] + self.fuel_offsets[row + 1], axis=-1)
        return (low + weight * (high - low)) * engine_on

    def fuel_pieces(self, engine_speed, max_torque):
        """The fuel rate at each engine speed as one max of affine pieces in torque over
        [0, max_torque] (the epigraph of the convex program): the sum of the two rows'
        weighted envelopes is piecewise affine with the union of their breakpoints.
        Returns slopes and offsets, arrays (pieces, n)."""
        engine_speed = np.atleast_1d(np.asarray(engine_speed, float))
        max_torque = np.broadcast_to(np.asarray(max_torque, float), engine_speed.shape)
        row, weight = self._fuel_rows(engine_speed)
        count = 2 * self.fuel_slopes.shape[1]
        out_s, out_o = np.empty((count, engine_speed.size)), np.empty((count, engine_speed.size))
        for k in range(engine_speed.size):
            points = [0.0, max(float(max_torque[k]), 1e-6)]
            for r in (row[k], row[k] + 1):
                points.extend(x for x in self.fuel_row_kinks[r] if 0.0 < x < points[1])
            t = np.unique(np.round(points, 6))      # kinks shared by both rows count once
            f = self.fuel_rate(np.full(t.size, engine_speed[k]), t)
            seg_s = np.diff(f) / np.diff(t)
            seg_o = f[:-1] - seg_s * t[:-1]
            pad = count - seg_s.size
            out_s[:, k] = np.concatenate((seg_s, np.full(pad, seg_s[-1])))
            out_o[:, k] = np.concatenate((seg_o, np.full(pad, seg_o[-1])))
        return out_s, out_o

    def motor_coefficients(self, motor_speed):
        """(d0, d1, d2, d3) at each motor speed."""
        return tuple(np.interp(motor_speed, self.motor_speed, d) for d in (self.d0, self.d1, self.d2, self.d3))

    def motor_power(self, motor_speed, motor_torque):
        """Motor electric power [W] (Eq. 3 with the conduction term)."""
        d0, d1, d2, d3 = self.motor_coefficients(motor_speed)
        t = np.asarray(motor_torque, float)
        return d0 * t * t + d1 * t + d2 + d3 * np.abs(t)

    def motor_torque_at_power(self, d0, d1, d2, d3, power):
        """Motor power solved for the torque: on the branch of the power's side of P(0) =
        d2, the larger root of d0 T^2 + (d1 +- d3) T + d2 = power (P rises with T over the
        motor's range: the vertex lies far on the generating side); where even the
        least-power torque draws more, that torque. Array path of ``ecms_core.motor_torque_at_power``."""
        slope = np.where(np.asarray(power) >= d2, d1 + d3, d1 - d3)
        return (-slope + np.sqrt(np.maximum(slope * slope - 4.0 * d0 * (d2 - power), 0.0))) / (2.0 * d0)

    def engine_max_torque(self, engine_speed):
        return self.engine_max_torque_table.many(engine_speed)

    def motor_torque_limits(self, motor_speed):
        return self.motor_min_torque_table.many(motor_speed), self.motor_max_torque_table.many(motor_speed)

    # --- Eqs. 8-11 ------------------------------------------------------------------
    def open_circuit_voltage(self, soc):
        """Cell OCV, affine in SoC (Eq. 8)."""
        return self.a0 * np.asarray(soc, float) + self.a1

    def battery_power(self, motor_power):
        """Net battery power (Eq. 9): motor plus auxiliaries through the converter."""
        v = self.vehicle
        return np.asarray(motor_power) + v.auxiliary_battery_power()

    def cell_current(self, battery_power, soc):
        """Cell current from Eq. 10; NaN where the power exceeds what the cells can give."""
        v = self.vehicle
        return cell_current_many(self.open_circuit_voltage(soc), battery_power, v.cells_in_series, v.cell_resistance)

    def soc_rate(self, battery_power, soc):
        """dx/dt = -I/Q (Eq. 11)."""
        return -self.cell_current(battery_power, soc) / self.vehicle.cell_capacity_c

    def battery_power_limits(self, soc):
        """P_bat range (Eq. 7) from the cell current limits at the affine OCV."""
        v = self.vehicle
        return battery_power_limits(self.open_circuit_voltage(soc), v.cells_in_series, v.cell_resistance,
                                    v.cell_current_min, v.cell_current_max, minimum=np.minimum)

    # --- Eq. 16: the simplified model -----------------------------------------------
    def simplified_coefficients(self, motor_speed):
        """(b0, b1, b2, b3) of Eq. 16 at each motor speed."""
        return tuple(np.interp(motor_speed, self.motor_speed, b) for b in (self.b0, self.b1, self.b2, self.b3))

    def simplified_soc_rate(self, motor_speed, motor_torque):
        b0, b1, b2, b3 = self.simplified_coefficients(motor_speed)
        t = np.asarray(motor_torque, float)
        return b0 * t * t + b1 * t + b2 + b3 * np.abs(t)

    def stop_recovery_soc(self, speeds, deceleration=STOP_DECELERATION_MPS2, soc=0.3, dt=0.05):
        """The SoC a stop from each speed [m/s] returns to the battery: the car braked at a
        constant ``deceleration`` on a level road, engine off, the motor regenerating what
        Eq. 1 leaves after drag and rolling resistance, within its torque limits and the
        cells' charging limit (the friction brakes take the rest), the motor's and the
        cells' losses of Eqs. 3 and 10 taken (the auxiliaries are not: they draw whether
        the car brakes or not). The kinetic energy a car carries is charge the battery gets
        back at its next stop: the calibrated laws weigh it (phev_ecms.ecms_core, the
        route's energy state)."""
        v = self.vehicle
        speed = np.array(speeds, float)
        recovered = np.zeros_like(speed)
        charging_limit = self.battery_power_limits(soc)[0]
        while np.any(speed > 0.0):
            moving = speed > 0.0
            now = speed[moving]
            wheel = self.wheel_torque_demand(now, -deceleration, 0.0)
            motor_speed = now / v.wheel_radius * v.final_drive_ratio
            t_min, _ = self.motor_torque_limits(motor_speed)
            motor = np.clip(self.motor_torque_for(wheel, 0.0, 1), t_min, 0.0)
            power = np.maximum(self.motor_power(motor_speed, motor), charging_limit)
            step = np.minimum(dt, now / deceleration)
            recovered[moving] += -self.cell_current(power, soc) / v.cell_capacity_c * step
            speed[moving] = np.maximum(now - deceleration * step, 0.0)
        return recovered

    def stop_recovery_table(self):
        """stop_recovery_soc on 0..60 m/s in steps of 1 m/s (computed once per model)."""
        if self._stop_recovery is None:
            speeds = np.arange(0.0, 61.0)
            self._stop_recovery = (speeds, self.stop_recovery_soc(speeds))
        return self._stop_recovery

    def scalar(self):
        return ScalarModel(self)


class ScalarModel:
    """The fitted model's pieces as the compiled ECMS takes them (phev_ecms.ecms_core
    evaluates them): the fuel envelope's pieces and kinks per map speed, d0..d2 and the
    torque limits as 1-D tables, a0/a1 and the cell data."""

    def __init__(self, model):
        self.model = model
        v = model.vehicle
        self.fuel_speeds = np.asarray(model.engine_speed, float)
        # the envelope's pieces and kinks per map speed
        self.fuel_rows, self.fuel_row_kinks = model.fuel_row_pieces, model.fuel_row_kinks
        self.start_fuel_kg = model.start_fuel_kg
        self.d = [Table1D(model.motor_speed, d) for d in (model.d0, model.d1, model.d2, model.d3)]
        self.a0, self.a1 = model.a0, model.a1
        self.engine_max_torque = model.engine_max_torque_table
        self.motor_max_torque = model.motor_max_torque_table
        self.motor_min_torque = model.motor_min_torque_table
        self.cells, self.resistance, self.capacity_c = v.cells_in_series, v.cell_resistance, v.cell_capacity_c
        self.aux_battery_power = v.auxiliary_battery_power()
        self.final_drive_ratio, self.final_drive_efficiency = v.final_drive_ratio, v.final_drive_efficiency
        self.gear_ratios, self.gear_efficiencies = list(v.gear_ratios), list(v.gear_efficiencies)
        self.cell_current_min, self.cell_current_max = v.cell_current_min, v.cell_current_max


def _least_squares(columns, target):
    matrix = np.column_stack(columns)
    coefficients, *_ = np.linalg.lstsq(matrix, target, rcond=None)
    return coefficients, matrix @ coefficients - target


# Least curvature of the motor power in torque [W/(N m)^2]: convex, and a true parabola for
# the ECMS's closed-form root (with the conduction term the free fit turns concave above
# ~600 rad/s, where field weakening leaves a narrow torque range).
MOTOR_CURVATURE_MIN = 1e-3


def _fit_with_abs(torque, target, conduction_term):
    """Least squares of ``target`` on (T^2, T, 1) and, with ``conduction_term``, |T|, with
    the T^2 coefficient >= MOTOR_CURVATURE_MIN and the |T| one >= 0 (a conduction loss
    cannot be a gain): where the free fit breaks a bound, that coefficient is held at it
    and the rest refitted (the constrained optimum of a least squares with one active
    bound). Returns (c0, c1, c2, c_abs), error."""
    use_abs, curvature = conduction_term, None
    for _ in range(3):
        columns = [torque, np.ones_like(torque)] + ([np.abs(torque)] if use_abs else [])
        fixed = 0.0 if curvature is None else curvature * torque ** 2
        if curvature is None:
            columns = [torque ** 2] + columns
        coefficients, error = _least_squares(tuple(columns), target - fixed)
        if curvature is not None:
            coefficients = np.concatenate(([curvature], coefficients))
        if not use_abs:
            coefficients = np.append(coefficients, 0.0)
        if use_abs and coefficients[3] < 0.0:
            use_abs = False
        elif coefficients[0] < MOTOR_CURVATURE_MIN and curvature is None:
            curvature = MOTOR_CURVATURE_MIN
        else:
            break
    return coefficients, error


def fit_quasi_static_model(vehicle, torque_points=41, conduction_term=True):
    """Fit c, d, a and b (Eqs. 3, 4, 8, 16) to the vehicle's maps by linear least squares;
    ``conduction_term``: with the |T| terms d3 and b3 (module docstring), else Eq. 3 and
    Eq. 16 as printed."""
    engine, motor, battery = component_models(vehicle)

    # Eq. 4 made convex: per map speed, the envelope of the plant's fuel map from 0 N m
    # (its idle completion) to full load
    fuel_map = engine.fuel_map
    rows = []
    for speed, values in zip(fuel_map.u_array, fuel_map.z_array):
        limit = engine.max_torque(speed)
        inside = fuel_map.v_array < limit - 1e-9
        torque = np.append(fuel_map.v_array[inside], limit)
        rows.append((speed, torque, np.append(values[inside], engine.fuel_rate(speed, limit))))
    envelopes = [convex_envelope(t, f) for _, t, f in rows]        # (hull, merged vertices) per row
    vertices = [merged for _, merged in envelopes]
    pieces = max(len(v) - 1 for v in vertices)
    fitted = [envelope_pieces(t, f, v, pieces) for (_, t, f), v in zip(rows, vertices)]
    fuel_slopes = np.array([s for s, _ in fitted])
    fuel_offsets = np.array([o for _, o in fitted])
    fuel_errors, fuel_values, fuel_rows = [], [], []
    for (speed, torque, fuel_row), (hull, v) in zip(rows, envelopes):
        error = np.interp(torque, torque[v], fuel_row[v]) - fuel_row
        relative = error / fuel_row
        on_hull = np.isin(np.arange(len(torque)), hull)
        gap = np.interp(torque, torque[hull], fuel_row[hull]) / fuel_row - 1.0
        concave = tuple((float(t), float(g)) for t, g, h in zip(torque, gap, on_hull) if not h and g < -1e-9)
        fuel_rows.append(FuelRowFit(float(speed), len(v) - 1, float(np.abs(relative[on_hull]).max()), concave))
        fuel_errors.append(error)
        fuel_values.append(fuel_row)
    fuel_errors = np.concatenate(fuel_errors)

    # Eq. 3: per motor speed, over the feasible torque range.
    motor_speed = np.unique(np.concatenate((motor.loss_map.u_array, motor.max_torque_curve.x_array)))
    d, b, motor_errors = [], [], []
    a_fit, ocv_errors = _fit_ocv(vehicle, battery)
    soc_mid = 0.5 * (vehicle.soc_min + vehicle.soc_max)
    ocv_mid = a_fit[0] * soc_mid + a_fit[1]
    soc_errors = []
    aux = vehicle.auxiliary_battery_power()
    for speed in motor_speed:
        torque = np.linspace(motor.min_torque(speed), motor.max_torque(speed), torque_points)
        power = motor.electric_power_many(speed, torque)
        coefficients, error = _fit_with_abs(torque, power, conduction_term)
        d.append(coefficients)
        motor_errors.append(error)
        # Eq. 16: SoC rate of the simple model (fitted motor power, constant OCV at mid-window)
        fitted_power = (coefficients[0] * torque ** 2 + coefficients[1] * torque + coefficients[2]
                        + coefficients[3] * np.abs(torque) + aux)
        current = cell_current_many(ocv_mid, fitted_power, vehicle.cells_in_series, vehicle.cell_resistance)
        ok = np.isfinite(current)
        current = current[ok]
        rate = -current / vehicle.cell_capacity_c
        # the conduction term's SoC rate to first order in the power (dI/dP = 1 / n V at no
        # load); the quadratic takes the rest (a free fit trades |T| for the current's
        # curvature and lands on the wrong sign)
        b3 = -coefficients[3] / (vehicle.cells_in_series * ocv_mid * vehicle.cell_capacity_c)
        coefficients_b, error_b = _least_squares((torque[ok] ** 2, torque[ok], np.ones(ok.sum())),
                                                 rate - b3 * np.abs(torque[ok]))
        coefficients_b = np.append(coefficients_b, b3)
        b.append(coefficients_b)
        soc_errors.append(error_b)
    d, b = np.array(d), np.array(b)
    motor_errors, soc_errors = np.concatenate(motor_errors), np.concatenate(soc_errors)

    report = FitReport(
        fuel_rms_kgps=float(np.sqrt(np.mean(fuel_errors ** 2))),
        fuel_max_kgps=float(np.abs(fuel_errors).max()),
        fuel_rms_relative=float(np.sqrt(np.mean(fuel_errors ** 2)) / np.mean(np.concatenate(fuel_values))),
        fuel_rows=tuple(fuel_rows),
        motor_rms_w=float(np.sqrt(np.mean(motor_errors ** 2))),
        motor_max_w=float(np.abs(motor_errors).max()),
        ocv_rms_v=float(np.sqrt(np.mean(ocv_errors ** 2))),
        ocv_max_v=float(np.abs(ocv_errors).max()),
        soc_rate_rms=float(np.sqrt(np.mean(soc_errors ** 2))),
        soc_rate_max=float(np.abs(soc_errors).max()),
    )
    return QuasiStaticModel(
        vehicle, fuel_map.u_array.copy(), fuel_slopes, fuel_offsets,
        motor_speed, d[:, 0], d[:, 1], d[:, 2], d[:, 3], float(a_fit[0]), float(a_fit[1]),
        b[:, 0], b[:, 1], b[:, 2], b[:, 3],
        engine.max_torque_curve, motor.max_torque_curve, motor.min_torque_curve, engine.start_fuel_kg, report)


def _fit_ocv(vehicle, battery):
    """Eq. 8 over the usable SoC window (the maps' OCV is fitted where the car operates)."""
    soc = battery.ocv_curve.x_array
    inside = (soc >= vehicle.soc_min - 1e-9) & (soc <= vehicle.soc_max + 1e-9)
    coefficients, error = _least_squares((soc[inside], np.ones(inside.sum())), battery.ocv_curve.y_array[inside])
    return coefficients, error
