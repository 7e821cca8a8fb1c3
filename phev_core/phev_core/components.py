"""Component physics from the measured maps: engine fuel rate, motor electric power,
battery open-circuit voltage and current (the "real car" of the plant simulator, and
the data the quasi-static model of Sec. 2 is fitted to).

Each component has a scalar method for the 100 Hz plant (plain floats, bisect on the
grid axes) and a vectorised one for whole arrays (fits, plots). How the maps are
completed where the sources leave gaps is stated at each builder.
"""

import math
from bisect import bisect_right

import numpy as np


def locate(axis, x):
    """Index i and weight w with x ~ axis[i] + w (axis[i+1] - axis[i]), clamped to the axis."""
    if x <= axis[0]:
        return 0, 0.0
    if x >= axis[-1]:
        return len(axis) - 2, 1.0
    i = bisect_right(axis, x) - 1
    return i, (x - axis[i]) / (axis[i + 1] - axis[i])


def bilinear(z, i, a, j, b):
    """z (rows of lists) at the fractional grid index (i + a, j + b), 0 <= a, b <= 1."""
    row0, row1 = z[i], z[i + 1]
    low = row0[j] + b * (row0[j + 1] - row0[j])
    high = row1[j] + b * (row1[j + 1] - row1[j])
    return low + a * (high - low)


def cell_current(ocv, power, cells, resistance):
    """Cell current for pack power ``power`` from Eq. 10, P = n (V I - R I^2), in the
    cancellation-free form of (V - sqrt(V^2 - 4 R P / n)) / 2R; None beyond the maximum power."""
    disc = ocv * ocv - 4.0 * resistance * power / cells
    if disc < 0.0:
        return None
    return 2.0 * power / cells / (ocv + math.sqrt(disc))


def cell_current_many(ocv, power, cells, resistance):
    """Array path of ``cell_current`` (Eq. 10): (V - sqrt(V^2 - 4 R P / n)) / 2R; NaN
    where the power exceeds what the cells can give."""
    disc = ocv * ocv - 4.0 * resistance * np.asarray(power) / cells
    with np.errstate(invalid='ignore'):
        return np.where(disc >= 0, (ocv - np.sqrt(disc)) / (2.0 * resistance), np.nan)


def pack_power(ocv, current, cells, resistance):
    """Pack power delivered at cell current ``current`` (Eq. 10), P = n (V I - R I^2)."""
    return cells * (ocv * current - resistance * current * current)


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
        self.x, self.y = self.x_array.tolist(), self.y_array.tolist()

    def __call__(self, x):
        i, w = locate(self.x, x)
        return self.y[i] + w * (self.y[i + 1] - self.y[i])

    def many(self, x):
        return np.interp(x, self.x_array, self.y_array)


class Table2D:
    """z(u, v) on a rectangular grid, bilinear, clamped at the edges."""

    def __init__(self, u, v, z):
        self.u_array, self.v_array, self.z_array = (np.asarray(a, float) for a in (u, v, z))
        self.u, self.v, self.z = self.u_array.tolist(), self.v_array.tolist(), self.z_array.tolist()

    def __call__(self, u, v):
        i, a = locate(self.u, u)
        j, b = locate(self.v, v)
        return bilinear(self.z, i, a, j, b)

    def many(self, u, v):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        ui = np.clip(np.searchsorted(self.u_array, u, side='right') - 1, 0, len(self.u) - 2)
        vj = np.clip(np.searchsorted(self.v_array, v, side='right') - 1, 0, len(self.v) - 2)
        a = np.clip((u - self.u_array[ui]) / (self.u_array[ui + 1] - self.u_array[ui]), 0.0, 1.0)
        b = np.clip((v - self.v_array[vj]) / (self.v_array[vj + 1] - self.v_array[vj]), 0.0, 1.0)
        z = self.z_array
        low = z[ui, vj] + b * (z[ui, vj + 1] - z[ui, vj])
        high = z[ui + 1, vj] + b * (z[ui + 1, vj + 1] - z[ui + 1, vj])
        return low + a * (high - low)


class Engine:
    """Fuel rate [kg/s] from the scaled 2-D map, full-load torque, idle.

    The map has no 0 N m column: fuel at 0 N m is extrapolated linearly from the two
    lowest torque columns (kept positive), which gives the idle and motoring fuel.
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

    def max_torque(self, speed):
        if speed < self.min_speed or speed > self.max_speed:
            return 0.0
        return self.max_torque_curve(speed)

    def fuel_rate(self, speed, torque):
        return self.fuel_map(speed, torque)


class Motor:
    """Electric power [W] of the motor and inverter from the scaled efficiency map.

    Losses L = |T w| (1/eta - 1) are built on the map's grid and interpolated in (w, T);
    generating mirrors them (same loss at -T as at +T, as ADVISOR does for this map).
    Gaps in the source: the 0 rpm row, the 0 N m column and the 4000 rpm row are
    placeholders (eta = 0.30). The 0 rpm row takes the losses of the first real row
    (copper losses dominate at low speed), the 0 N m column is extrapolated from the
    two lowest torque columns (>= 0), and above the last real row (392.7 rad/s) the
    torque limit continues at constant power up to ``max_speed`` with the losses of
    that row.
    """

    def __init__(self, vehicle, max_speed):
        eff = vehicle.motor_efficiency
        speed, torque, eta = eff.speed, eff.torque, eff.values
        valid_rows = slice(1, len(speed) - 1) if eta[-1].max() <= 0.3 + 1e-9 else slice(1, len(speed))
        w, t, e = speed[valid_rows], torque[1:], eta[valid_rows, 1:]
        loss = np.abs(np.outer(w, t)) * (1.0 / e - 1.0)
        slope = (loss[:, 1] - loss[:, 0]) / (t[1] - t[0])
        loss_zero = np.maximum(loss[:, 0] - slope * t[0], 0.0)
        loss = np.column_stack((loss_zero, loss))
        grid_speed = np.concatenate(([0.0], w))
        loss = np.vstack((loss[0], loss))
        grid_torque = np.concatenate(([0.0], t))
        self.loss_map = Table2D(grid_speed, grid_torque, loss)
        # Spin loss with the inverter idle (iron and friction): P = a w + b w^2 fitted to the
        # zero-torque losses of the measured rows, so its drag torque a + b w stays finite at
        # standstill (the 0 rpm row of the map is a copy, not a measurement)
        (self.spin_a, self.spin_b), *_ = np.linalg.lstsq(np.column_stack((w, w * w)), loss_zero, rcond=None)

        curve_w = vehicle.motor_max_torque.x
        curve_t = vehicle.motor_max_torque.y
        keep = curve_t > 0
        last_w, last_t = curve_w[keep][-1], curve_t[keep][-1]
        extra_w = np.linspace(last_w, max_speed, 8)[1:]
        self.max_torque_curve = Table1D(np.concatenate((curve_w[keep], extra_w)),
                                        np.concatenate((curve_t[keep], last_t * last_w / extra_w)))
        gen_w, gen_t = vehicle.motor_min_torque.x, vehicle.motor_min_torque.y
        keep = gen_t < 0
        last_gw, last_gt = gen_w[keep][-1], gen_t[keep][-1]
        self.min_torque_curve = Table1D(np.concatenate((gen_w[keep], extra_w)),
                                        np.concatenate((gen_t[keep], last_gt * last_gw / extra_w)))
        self.max_speed = max_speed

    def max_torque(self, speed):
        return 0.0 if speed > self.max_speed else self.max_torque_curve(speed)

    def min_torque(self, speed):
        return 0.0 if speed > self.max_speed else self.min_torque_curve(speed)

    def electric_power(self, speed, torque):
        return torque * speed + self.loss_map(speed, abs(torque))

    def spin_drag_torque(self, speed):
        """Shaft torque the spin loss costs with the inverter idle (0 at standstill)."""
        return max(self.spin_a + self.spin_b * speed, 0.0) if speed > 0.0 else 0.0

    def electric_power_many(self, speed, torque):
        torque = np.asarray(torque, float)
        return torque * speed + self.loss_map.many(speed, np.abs(torque))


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

    def power_limits(self, ocv):
        """Pack power range (Eq. 7) at cell OCV ``ocv``."""
        return battery_power_limits(ocv, self.cells, self.resistance, self.current_min, self.current_max)
