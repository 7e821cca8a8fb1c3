"""Component physics from the measured maps: engine fuel rate, motor electric power,
battery open-circuit voltage and current (the "real car" of the plant simulator, and
the data the quasi-static model of Sec. 2 is fitted to).

Each component has a scalar method (the compiled look-ups of phev_core.compiled, which
the plant's kernel uses on the same packed tables) and a vectorised one for whole arrays
(fits, plots). How the maps are
completed where the sources leave gaps is stated at each builder.
"""

import numpy as np

from phev_core import compiled


def cell_current(ocv, power, cells, resistance):
    """Cell current for pack power ``power`` (Eq. 10, phev_core.compiled.cell_current);
    None beyond the maximum power."""
    current = compiled.cell_current(ocv, power, cells, resistance)
    return None if current != current else current


def cell_current_many(ocv, power, cells, resistance):
    """Array path of ``cell_current`` (Eq. 10): (V - sqrt(V^2 - 4 R P / n)) / 2R; NaN
    where the power exceeds what the cells can give."""
    disc = ocv * ocv - 4.0 * resistance * np.asarray(power) / cells
    with np.errstate(invalid='ignore'):
        return np.where(disc >= 0, (ocv - np.sqrt(disc)) / (2.0 * resistance), np.nan)


# Eq. 10's pack power: the compiled kernel, for floats and numpy arrays alike
pack_power = compiled.pack_power


def battery_power_limits(ocv, cells, resistance, current_min, current_max, minimum=min):
    """Eq. 7: the pack power range at cell OCV ``ocv`` from the cell current limits. Above
    the current of maximum power (V / 2R) more current gives less power, so the upper
    limit is taken there. ``minimum``: ``min`` for floats, ``np.minimum`` for arrays."""
    i_peak = minimum(current_max, ocv / (2.0 * resistance))
    return pack_power(ocv, current_min, cells, resistance), pack_power(ocv, i_peak, cells, resistance)


class Table1D:
    """y(x), piecewise linear, clamped at the ends."""

    def __init__(self, x, y):
        self.x_array, self.y_array = np.asarray(x, float), np.asarray(y, float)
        self.packed = compiled.pack_table1(self.x_array, self.y_array)

    def __call__(self, x):
        return compiled.table1(self.packed, 0, x)

    def many(self, x):
        return np.interp(x, self.x_array, self.y_array)


class Table2D:
    """z(u, v) on a rectangular grid, bilinear, clamped at the edges."""

    def __init__(self, u, v, z):
        self.u_array, self.v_array, self.z_array = (np.asarray(a, float) for a in (u, v, z))
        self.packed = compiled.pack_table2(self.u_array, self.v_array, self.z_array)

    def __call__(self, u, v):
        return compiled.table2(self.packed, 0, u, v)

    def many(self, u, v):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        ui = np.clip(np.searchsorted(self.u_array, u, side='right') - 1, 0, self.u_array.size - 2)
        vj = np.clip(np.searchsorted(self.v_array, v, side='right') - 1, 0, self.v_array.size - 2)
        a = np.clip((u - self.u_array[ui]) / (self.u_array[ui + 1] - self.u_array[ui]), 0.0, 1.0)
        b = np.clip((v - self.v_array[vj]) / (self.v_array[vj + 1] - self.v_array[vj]), 0.0, 1.0)
        z = self.z_array
        low = z[ui, vj] + b * (z[ui, vj + 1] - z[ui, vj])
        high = z[ui + 1, vj] + b * (z[ui + 1, vj + 1] - z[ui + 1, vj])
        return low + a * (high - low)


class Engine:
    """Fuel rate [kg/s] from the scaled 2-D map, full-load torque, idle, start fuel.

    The map has no 0 N m column: fuel at 0 N m is extrapolated linearly from the two
    lowest torque columns (kept positive), which gives the idle and motoring fuel.
    A warm restart costs the fuel of ``vehicle.engine_restart_idle_s`` of idling (the
    vehicle file cites its source).
    """

    def __init__(self, vehicle, idle_speed, torque_lag_s):
        fuel = vehicle.engine_fuel_rate
        slope = (fuel.values[:, 1] - fuel.values[:, 0]) / (fuel.torque[1] - fuel.torque[0])
        zero_torque = np.maximum(fuel.values[:, 0] - slope * fuel.torque[0], 0.05 * fuel.values[:, 0])
        self.fuel_map = Table2D(fuel.speed, np.concatenate(([0.0], fuel.torque)),
                                np.column_stack((zero_torque, fuel.values)))
        self.max_torque_curve = Table1D(vehicle.engine_max_torque.x, vehicle.engine_max_torque.y)
        self.min_speed = float(vehicle.engine_max_torque.x[0])
        self.max_speed = float(vehicle.engine_max_torque.x[-1])
        self.idle_speed = idle_speed
        self.torque_lag_s = torque_lag_s
        self.start_fuel_kg = self.fuel_rate(idle_speed, 0.0) * vehicle.engine_restart_idle_s

    def max_torque(self, speed):
        if speed < self.min_speed or speed > self.max_speed:
            return 0.0
        return self.max_torque_curve(speed)

    def fuel_rate(self, speed, torque):
        return self.fuel_map(speed, torque)


# Terms of the motor loss model, P_loss = sum_k coefficient_k * term_k(w, T), every coefficient >= 0
MOTOR_LOSS_TERMS = ('inverter_constant', 'iron_hysteresis', 'iron_eddy', 'inverter_conduction', 'copper',
                    'field_weakening')


class MotorLossModel:
    """Losses of a permanent-magnet motor and its inverter [W] from their physical causes:

        P_loss = k0 + k1 w + k2 w^2 + k3 |T| + k4 T^2 + k5 max(w - w_b, 0)^2

    k0 the inverter's switching loss at zero current; k1 w hysteresis iron loss and
    bearing friction; k2 w^2 eddy-current iron loss and windage; k3 |T| the inverter's
    conduction loss (current ~ torque); k4 T^2 the copper loss of the torque current;
    k5 (w - w_b)^2 the copper loss of the field-weakening current above the base speed
    w_b. Every coefficient is non-negative (a loss cannot be a gain), so the fit is a
    non-negative least squares on the map's measured points, in relative error (low
    torque, where the map matters most for efficiency, counts as much as high torque).

    With the inverter idle (zero torque command) only the magnets' iron loss and the
    mechanical friction remain: the spin loss k1 w + k2 w^2, a drag on the shaft.
    """

    def __init__(self, coefficients, base_speed):
        self.coefficients = tuple(float(c) for c in coefficients)
        self.base_speed = float(base_speed)

    @staticmethod
    def terms(speed, torque, base_speed):
        speed, torque = np.broadcast_arrays(np.asarray(speed, float), np.asarray(torque, float))
        return np.stack((np.ones_like(speed), speed, speed * speed, np.abs(torque), torque * torque,
                         np.maximum(speed - base_speed, 0.0) ** 2), axis=-1)

    @classmethod
    def fit(cls, speed, torque, loss, base_speed, floor_w=300.0):
        """Fit to measured losses; relative weights 1 / max(loss, floor_w)."""
        from scipy.optimize import nnls
        matrix = cls.terms(speed, torque, base_speed)
        weight = 1.0 / np.maximum(np.asarray(loss, float), floor_w)
        coefficients, _ = nnls(matrix * weight[:, None], np.asarray(loss, float) * weight)
        return cls(coefficients, base_speed)

    def loss_many(self, speed, torque):
        return self.terms(speed, torque, self.base_speed) @ np.asarray(self.coefficients)

    def spin_loss(self, speed):
        """Iron and friction loss with the inverter idle [W]."""
        k = self.coefficients
        return k[1] * speed + k[2] * speed * speed


class Motor:
    """Electric power [W] of the motor and inverter: the measured map where it is
    measured, the physical loss model of ``MotorLossModel`` where the source is silent.

    Losses are built on the map's grid over signed torque (generating losses from the
    map's generating quadrant where it has one; a motoring-only map is mirrored, as
    ADVISOR does) and interpolated bilinearly in (w, T). A cell counts as measured when
    its speed and torque are non-zero, it lies within the torque limits at its speed and
    it is not a placeholder (eta <= 0.30). Everything else (the 0 rpm row, the 0 N m
    column, the padding beyond the torque limits) takes the loss model fitted to the
    measured cells. Beyond the map's last speed the torque limit continues at constant
    power up to ``max_speed`` with the losses of that row.

    A zero torque command idles the inverter: no electric power, and the spin loss acts
    as a drag torque on the shaft (``spin_drag_torque``).
    """

    PLACEHOLDER_EFFICIENCY = 0.30

    def __init__(self, vehicle, max_speed):
        eff = vehicle.motor_efficiency
        speed, torque, eta = eff.speed, eff.torque, eff.values
        mirrored = 0
        if torque.min() >= 0.0:          # motoring quadrant only: its losses are mirrored below
            positive = torque[::-1][:-1] if torque[0] == 0.0 else torque[::-1]
            mirrored = len(positive)
            torque = np.concatenate((-positive, torque))
            eta = np.column_stack((eta[:, ::-1][:, :mirrored], eta))

        curve_w = vehicle.motor_max_torque.x
        curve_t = vehicle.motor_max_torque.y
        gen_w, gen_t = vehicle.motor_min_torque.x, vehicle.motor_min_torque.y
        upper = np.interp(speed, curve_w, curve_t)[:, None]
        lower = np.interp(speed, gen_w, gen_t)[:, None]
        w, t = np.meshgrid(speed, torque, indexing='ij')
        mechanical = np.abs(w * t)
        # ADVISOR's convention: motoring P_el = P_mech / eta, generating P_el = eta P_mech
        loss = np.where(t > 0.0, mechanical * (1.0 / eta - 1.0), mechanical * (1.0 - eta))
        if mirrored:                     # ADVISOR's rule for such maps: the same loss at -T as at +T
            loss[:, :mirrored] = loss[:, ::-1][:, :mirrored]
        measured = ((w > 0.0) & (t != 0.0) & (t <= upper + 1e-6) & (t >= lower - 1e-6)
                    & (eta > self.PLACEHOLDER_EFFICIENCY + 1e-9))
        if measured.sum() < 6:
            raise ValueError("motor efficiency map has fewer than 6 measured points within its torque limits")
        # base speed: the last speed of full torque (field weakening begins beyond it)
        base_speed = float(curve_w[np.flatnonzero(curve_t >= curve_t.max() * (1.0 - 1e-3))[-1]])
        self.loss_model = MotorLossModel.fit(w[measured], t[measured], loss[measured], base_speed)
        self.fit_relative_rms = float(np.sqrt(np.mean(
            (self.loss_model.loss_many(w[measured], t[measured]) / loss[measured] - 1.0) ** 2)))
        self.measured = measured
        completed = np.where(measured, loss, self.loss_model.loss_many(w, t))
        last_row = np.flatnonzero(measured.any(axis=1))[-1]
        self.loss_map = Table2D(speed[:last_row + 1], torque, completed[:last_row + 1])

        keep = curve_t > 0
        last_w, last_t = curve_w[keep][-1], curve_t[keep][-1]
        extra_w = np.linspace(last_w, max_speed, 8)[1:] if max_speed > last_w else np.array([])
        self.max_torque_curve = Table1D(np.concatenate((curve_w[keep], extra_w)),
                                        np.concatenate((curve_t[keep], last_t * last_w / extra_w)))
        keep = gen_t < 0
        last_gw, last_gt = gen_w[keep][-1], gen_t[keep][-1]
        self.min_torque_curve = Table1D(np.concatenate((gen_w[keep], extra_w)),
                                        np.concatenate((gen_t[keep], last_gt * last_gw / extra_w)))
        self.max_speed = max_speed
        self.spin_a, self.spin_b = self.loss_model.coefficients[1:3]

    def max_torque(self, speed):
        return 0.0 if speed > self.max_speed else self.max_torque_curve(speed)

    def min_torque(self, speed):
        return 0.0 if speed > self.max_speed else self.min_torque_curve(speed)

    def electric_power(self, speed, torque):
        """With the inverter active (any torque, zero included)."""
        return torque * speed + self.loss_map(speed, torque)

    def spin_drag_torque(self, speed):
        """Shaft torque the spin loss costs with the inverter idle (k1 + k2 w, finite at
        standstill, 0 when the shaft stands)."""
        return self.spin_a + self.spin_b * speed if speed > 0.0 else 0.0

    def spin_drag_torque_many(self, speed):
        """Array path of ``spin_drag_torque``."""
        speed = np.asarray(speed, float)
        return np.where(speed > 0.0, self.spin_a + self.spin_b * speed, 0.0)

    def electric_power_many(self, speed, torque):
        torque = np.asarray(torque, float)
        return torque * speed + self.loss_map.many(speed, torque)

    def efficiency_many(self, speed, torque):
        """Motoring P_mech / P_el, generating P_el / P_mech (NaN at zero mechanical power)."""
        torque = np.asarray(torque, float)
        mechanical = torque * speed
        electric = self.electric_power_many(speed, torque)
        with np.errstate(invalid='ignore', divide='ignore'):
            return np.where(mechanical > 0, mechanical / electric,
                            np.where(mechanical < 0, electric / mechanical, np.nan))


class Battery:
    """n_c cells in series: nonlinear OCV(SoC) per cell, constant resistance (Eq. 10)."""

    def __init__(self, vehicle):
        self.cells = vehicle.cells_in_series
        self.resistance = vehicle.cell_resistance
        self.capacity_c = vehicle.cell_capacity_c
        self.current_min = vehicle.cell_current_min
        self.current_max = vehicle.cell_current_max
        self.soc_min, self.soc_max = vehicle.soc_min, vehicle.soc_max
        self.ocv_curve = Table1D(vehicle.ocv.x, vehicle.ocv.y)

    def ocv(self, soc):
        return self.ocv_curve(soc)

    def current(self, ocv, power):
        """Cell current for pack power ``power`` (Eq. 10); None beyond the maximum power."""
        return cell_current(ocv, power, self.cells, self.resistance)

    def power(self, ocv, current):
        """Pack power delivered at cell current ``current`` (Eq. 10)."""
        return pack_power(ocv, current, self.cells, self.resistance)

