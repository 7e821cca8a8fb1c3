"""The compiled building blocks of the 100 Hz paths (numba ``@njit(cache=True)``): map
look-ups on flat float64 arrays and the cell equations of Eq. 10.

Every table lives in one flat array (``FlatData``) at an offset: a 1-D table is
``[n, x_0..x_n-1, y_0..y_n-1]``, a 2-D table ``[nu, nv, u.., v.., z row-major]``. The
plant and ECMS kernels take one such array per component set, so a call from Python
unboxes a handful of arrays, not dozens. The plain-Python callers (``Table1D``,
``Table2D``, ``cell_current`` in phev_core.components) use these same functions, so
each look-up and each cell equation has one implementation.

Arithmetic is written in the order of the Python it replaced (no fastmath, no FMA
contraction), so results are the same to the last bit.
"""

import math

import numpy as np
from numba import njit, types

# njit with an on-disk cache next to the source: compiled once per machine, loaded after
compiled = njit(cache=True, nogil=True)


def compiled_with(signature):
    """``compiled`` with an explicit signature: compiled (or loaded from the cache) at
    import, and usable as a first-class function argument of another kernel."""
    return njit(signature, cache=True, nogil=True)


_ARRAY = types.float64[::1]
# A controller the plant's compiled loop calls once per step:
#   (controller state, controller data, law state, law data, time s, position m (odometer),
#    latitude, longitude (degrees, the GPS fix), wheel torque demand N m, motor speed rad/s, gear, SoC)
#   -> (engine on, engine torque, motor torque)
CONTROLLER_SIGNATURE = types.Tuple((types.boolean, types.float64, types.float64))(
    _ARRAY, _ARRAY, _ARRAY, _ARRAY, types.float64, types.float64, types.float64, types.float64, types.float64,
    types.float64, types.int64, types.float64)


@compiled
def bisect_right(data, start, n, x):
    """bisect.bisect_right on the sorted data[start:start+n]: the count of entries <= x."""
    low, high = 0, n
    while low < high:
        middle = (low + high) // 2
        if x < data[start + middle]:
            high = middle
        else:
            low = middle + 1
    return low


@compiled
def locate(data, start, n, x):
    """Index i and weight w with x ~ axis[i] + w (axis[i+1] - axis[i]) for the axis
    data[start:start+n], clamped to the axis."""
    if x <= data[start]:
        return 0, 0.0
    if x >= data[start + n - 1]:
        return n - 2, 1.0
    i = bisect_right(data, start, n, x) - 1
    return i, (x - data[start + i]) / (data[start + i + 1] - data[start + i])


@compiled
def table1(data, offset, x):
    """y(x) of the 1-D table at ``offset``: piecewise linear, clamped at the ends."""
    n = int(data[offset])
    i, w = locate(data, offset + 1, n, x)
    y = offset + 1 + n + i
    return data[y] + w * (data[y + 1] - data[y])


@compiled
def table2(data, offset, u, v):
    """z(u, v) of the 2-D table at ``offset``: bilinear, clamped at the edges."""
    nu, nv = int(data[offset]), int(data[offset + 1])
    i, a = locate(data, offset + 2, nu, u)
    j, b = locate(data, offset + 2 + nu, nv, v)
    return bilinear(data, offset + 2 + nu + nv + i * nv + j, nv, a, b)


@compiled
def bilinear(data, corner, stride, a, b):
    """The bilinear blend of the cell whose low corner is data[corner], in a row-major grid
    of rows ``stride`` long, at weights a (across rows) and b (along a row)."""
    far = corner + stride
    low = data[corner] + b * (data[corner + 1] - data[corner])
    high = data[far] + b * (data[far + 1] - data[far])
    return low + a * (high - low)


@compiled
def cell_current(ocv, power, cells, resistance):
    """Cell current for pack power ``power`` from Eq. 10, P = n (V I - R I^2), in the
    cancellation-free form of (V - sqrt(V^2 - 4 R P / n)) / 2R; NaN beyond the maximum power."""
    disc = ocv * ocv - 4.0 * resistance * power / cells
    if disc < 0.0:
        return math.nan
    return 2.0 * power / cells / (ocv + math.sqrt(disc))


@compiled
def pack_power(ocv, current, cells, resistance):
    """Pack power delivered at cell current ``current`` (Eq. 10), P = n (V I - R I^2)."""
    return cells * (ocv * current - resistance * current * current)


@compiled
def battery_power_limits(ocv, cells, resistance, current_min, current_max):
    """Eq. 7: the pack power range at cell OCV ``ocv`` from the cell current limits. Above
    the current of maximum power (V / 2R) more current gives less power, so the upper
    limit is taken there."""
    i_peak = min(current_max, ocv / (2.0 * resistance))
    return pack_power(ocv, current_min, cells, resistance), pack_power(ocv, i_peak, cells, resistance)


def pack_table1(x, y):
    x, y = np.asarray(x, float), np.asarray(y, float)
    return np.concatenate(([x.size], x, y))


def pack_table2(u, v, z):
    u, v, z = np.asarray(u, float), np.asarray(v, float), np.asarray(z, float)
    return np.concatenate(([u.size, v.size], u, v, z.ravel()))


class FlatData:
    """Builds a flat float64 array: ``slots`` scalar slots first (set by index), then
    tables appended, each slot holding a table's offset."""

    def __init__(self, slots):
        self.head = np.full(slots, np.nan)
        self.parts, self.size = [], slots

    def set(self, slot, value):
        self.head[slot] = float(value)

    def table(self, slot, packed):
        self.head[slot] = self.size
        self.parts.append(packed)
        self.size += packed.size

    def array(self):
        if np.isnan(self.head).any():
            raise ValueError(f"flat data slots {np.flatnonzero(np.isnan(self.head)).tolist()} were not set")
        return np.concatenate([self.head] + self.parts)
