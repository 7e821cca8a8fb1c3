"""The quasi-static powertrain model of the paper's Sec. 2 (Eqs. 1-11, Eq. 16).

Post-transmission parallel hybrid: the motor drives the front axle through the final
drive only, the engine through a clutch, the 5-speed gearbox and the final drive.
The speed-dependent coefficients are fitted by least squares to the plant's maps
(phev_core.components), as the paper does from Autonomie's maps (Fig. 2):

- fuel rate affine in engine torque per engine speed:   mdot = c0(w) T + c1(w)   (Eq. 4)
- motor electric power quadratic in torque per speed:   P = d0 T^2 + d1 T + d2   (Eq. 3)
- cell open-circuit voltage affine in SoC:              Voc = a0 x + a1          (Eq. 8)
- simplified model, SoC rate quadratic in motor torque: xdot = b0 T^2 + b1 T + b2 (Eq. 16)

Everything is vectorised over numpy arrays (the planner evaluates whole routes);
``ScalarModel`` is the plain-float fast path for 100 Hz use.
"""

import math
from dataclasses import dataclass

import numpy as np

from phev_core.components import (Battery, Engine, Motor, Table1D, battery_power_limits, cell_current,
                                  cell_current_many)

GRAVITY = 9.81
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


@dataclass(frozen=True)
class FitReport:
    """Root-mean-square and largest errors of each least-squares fit, in SI units."""

    fuel_rms_kgps: float
    fuel_max_kgps: float
    fuel_rms_relative: float
    motor_rms_w: float
    motor_max_w: float
    ocv_rms_v: float
    ocv_max_v: float
    soc_rate_rms: float
    soc_rate_max: float


class QuasiStaticModel:
    """Eqs. 1-11 and 16 with coefficients fitted to a vehicle's maps."""

    def __init__(self, vehicle, engine_speed, c0, c1, motor_speed, d0, d1, d2, a0, a1, b0, b1, b2,
                 engine_max_torque, motor_max_torque, motor_min_torque, report):
        self.vehicle = vehicle
        self.engine_speed, self.c0, self.c1 = engine_speed, c0, c1
        self.motor_speed, self.d0, self.d1, self.d2 = motor_speed, d0, d1, d2
        self.a0, self.a1 = a0, a1
        self.b0, self.b1, self.b2 = b0, b1, b2
        self.engine_max_torque_table = engine_max_torque
        self.motor_max_torque_table = motor_max_torque
        self.motor_min_torque_table = motor_min_torque
        self.report = report
        self.gear_ratios = np.asarray(vehicle.gear_ratios)
        self.gear_efficiencies = np.asarray(vehicle.gear_efficiencies)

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

    def fuel_coefficients(self, engine_speed):
        return (np.interp(engine_speed, self.engine_speed, self.c0),
                np.interp(engine_speed, self.engine_speed, self.c1))

    def fuel_rate(self, engine_speed, engine_torque, engine_on=1.0):
        """Fuel mass rate [kg/s] (Eq. 4 without the price)."""
        c0, c1 = self.fuel_coefficients(engine_speed)
        return (c0 * np.asarray(engine_torque) + c1) * engine_on

    def motor_coefficients(self, motor_speed):
        return tuple(np.interp(motor_speed, self.motor_speed, d) for d in (self.d0, self.d1, self.d2))

    def motor_power(self, motor_speed, motor_torque):
        """Motor electric power [W] (Eq. 3)."""
        d0, d1, d2 = self.motor_coefficients(motor_speed)
        t = np.asarray(motor_torque, float)
        return d0 * t * t + d1 * t + d2

    def motor_torque_at_power(self, d0, d1, d2, power):
        """Eq. 3 solved for the torque: the larger root of d0 T^2 + d1 T + d2 = power (P
        rises with T over the motor's range: the vertex lies far on the generating side);
        where even the least-power torque draws more, that torque, -d1 / 2 d0.
        Array path of ``ScalarModel.motor_torque_at_power``."""
        return (-d1 + np.sqrt(np.maximum(d1 * d1 - 4.0 * d0 * (d2 - power), 0.0))) / (2.0 * d0)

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
    def simplified_soc_rate(self, motor_speed, motor_torque):
        b = [np.interp(motor_speed, self.motor_speed, c) for c in (self.b0, self.b1, self.b2)]
        t = np.asarray(motor_torque, float)
        return b[0] * t * t + b[1] * t + b[2]

    def scalar(self):
        return ScalarModel(self)


class ScalarModel:
    """Plain-float evaluation of the fitted model for 100 Hz loops (no numpy calls)."""

    def __init__(self, model):
        self.model = model
        v = model.vehicle
        self.c0 = Table1D(model.engine_speed, model.c0)
        self.c1 = Table1D(model.engine_speed, model.c1)
        self.d = [Table1D(model.motor_speed, d) for d in (model.d0, model.d1, model.d2)]
        self.a0, self.a1 = model.a0, model.a1
        self.engine_max_torque = model.engine_max_torque_table
        self.motor_max_torque = model.motor_max_torque_table
        self.motor_min_torque = model.motor_min_torque_table
        self.cells, self.resistance, self.capacity_c = v.cells_in_series, v.cell_resistance, v.cell_capacity_c
        self.aux_battery_power = v.auxiliary_battery_power()
        self.final_drive_ratio, self.final_drive_efficiency = v.final_drive_ratio, v.final_drive_efficiency
        self.gear_ratios, self.gear_efficiencies = list(v.gear_ratios), list(v.gear_efficiencies)
        self.cell_current_min, self.cell_current_max = v.cell_current_min, v.cell_current_max

    def fuel_rate(self, engine_speed, engine_torque):
        return self.c0(engine_speed) * engine_torque + self.c1(engine_speed)

    def motor_power(self, motor_speed, motor_torque):
        d0, d1, d2 = (d(motor_speed) for d in self.d)
        return (d0 * motor_torque + d1) * motor_torque + d2

    @staticmethod
    def motor_torque_at_power(d0, d1, d2, power):
        """Float path of ``QuasiStaticModel.motor_torque_at_power``; None where even the
        least-power torque draws more than ``power``."""
        disc = d1 * d1 - 4.0 * d0 * (d2 - power)
        if disc < 0.0:
            return None
        return (-d1 + math.sqrt(disc)) / (2.0 * d0)

    def soc_rate(self, battery_power, soc):
        """-I/Q from Eq. 10 with the affine OCV; None beyond the cells' maximum power."""
        current = cell_current(self.a0 * soc + self.a1, battery_power, self.cells, self.resistance)
        return None if current is None else -current / self.capacity_c


def _least_squares(columns, target):
    matrix = np.column_stack(columns)
    coefficients, *_ = np.linalg.lstsq(matrix, target, rcond=None)
    return coefficients, matrix @ coefficients - target


def fit_quasi_static_model(vehicle, torque_points=41):
    """Fit c, d, a and b (Eqs. 3, 4, 8, 16) to the vehicle's maps by linear least squares."""
    engine, motor, battery = component_models(vehicle)

    # Eq. 4: per map speed, over the map's torque columns within full load.
    fuel = vehicle.engine_fuel_rate
    c0, c1, fuel_errors, fuel_values = [], [], [], []
    for speed, row in zip(fuel.speed, fuel.values):
        inside = fuel.torque <= engine.max_torque(speed) + 1e-9
        torque = fuel.torque[inside]
        (slope, offset), error = _least_squares((torque, np.ones_like(torque)), row[inside])
        c0.append(slope)
        c1.append(offset)
        fuel_errors.append(error)
        fuel_values.append(row[inside])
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
        coefficients, error = _least_squares((torque ** 2, torque, np.ones_like(torque)), power)
        d.append(coefficients)
        motor_errors.append(error)
        # Eq. 16: SoC rate of the simple model (fitted motor power, constant OCV at mid-window)
        fitted_power = coefficients[0] * torque ** 2 + coefficients[1] * torque + coefficients[2] + aux
        current = cell_current_many(ocv_mid, fitted_power, vehicle.cells_in_series, vehicle.cell_resistance)
        ok = np.isfinite(current)
        current = current[ok]
        rate = -current / vehicle.cell_capacity_c
        coefficients_b, error_b = _least_squares((torque[ok] ** 2, torque[ok], np.ones(ok.sum())), rate)
        b.append(coefficients_b)
        soc_errors.append(error_b)
    d, b = np.array(d), np.array(b)
    motor_errors, soc_errors = np.concatenate(motor_errors), np.concatenate(soc_errors)

    report = FitReport(
        fuel_rms_kgps=float(np.sqrt(np.mean(fuel_errors ** 2))),
        fuel_max_kgps=float(np.abs(fuel_errors).max()),
        fuel_rms_relative=float(np.sqrt(np.mean(fuel_errors ** 2)) / np.mean(np.concatenate(fuel_values))),
        motor_rms_w=float(np.sqrt(np.mean(motor_errors ** 2))),
        motor_max_w=float(np.abs(motor_errors).max()),
        ocv_rms_v=float(np.sqrt(np.mean(ocv_errors ** 2))),
        ocv_max_v=float(np.abs(ocv_errors).max()),
        soc_rate_rms=float(np.sqrt(np.mean(soc_errors ** 2))),
        soc_rate_max=float(np.abs(soc_errors).max()),
    )
    return QuasiStaticModel(
        vehicle, np.asarray(fuel.speed), np.array(c0), np.array(c1),
        motor_speed, d[:, 0], d[:, 1], d[:, 2], float(a_fit[0]), float(a_fit[1]), b[:, 0], b[:, 1], b[:, 2],
        engine.max_torque_curve, motor.max_torque_curve, motor.min_torque_curve, report)


def _fit_ocv(vehicle, battery):
    """Eq. 8 over the usable SoC window (the maps' OCV is fitted where the car operates)."""
    soc = battery.ocv_curve.x_array
    inside = (soc >= vehicle.soc_min - 1e-9) & (soc <= vehicle.soc_max + 1e-9)
    coefficients, error = _least_squares((soc[inside], np.ones(inside.sum())), battery.ocv_curve.y_array[inside])
    return coefficients, error
