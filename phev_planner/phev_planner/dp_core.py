"""The DP's backward recursion (Sec. 3.2, Eq. 17) compiled (numba, threads over the SoC
grid): the per-stage work of ``DPProblem.solve`` (phev_planner.dp documents the method)
in one fused loop per state instead of several passes over grid x control arrays.

Arithmetic follows the array code it replaced term by term (the cell current in
``cell_current_many``'s form, the interpolation of ``DPProblem.interpolate``, infeasible
or off-grid transitions at UNREACHABLE) except that the two divisions of the inner loop
(by 2 R and by the cell capacity) are multiplications by reciprocals taken once: the
cost-to-go moves by a few ulp, the bound's fuel and trajectory (from the forward pass's
array code) did not change on the shipped trips, and a bound takes 25-35 % less time.
The controls are looped per engine layer, so the state loop has no branch on it.
"""

import math

import numpy as np
from numba import njit, prange


@njit(cache=True, parallel=True, nogil=True)
def backward(cost_to_go, grid, grid_penalty, battery_power, feasible, fuel_cost, stage_time, engine_on_columns,
             ocv_grid, first, cells, resistance, current_min, current_max, capacity_c, start_cost, unreachable):
    """Fill cost_to_go[k] (k = N-1 .. 0; (N+1) x 2 x M, engine off/on layers) from
    cost_to_go[N] (the final cost, set by the caller): the grid points from first[k] up
    (those below UNREACHABLE); ``ocv_grid`` the cell OCV at each grid point."""
    n = stage_time.size
    m = grid.size
    controls = battery_power.shape[1]
    scale = 1.0 / (grid[1] - grid[0])
    values = np.empty((2, m))
    # per stage, the feasible controls of each engine layer (off: 0, on: 1) and their terms
    power_term = np.empty((2, controls))
    fuel = np.empty((2, controls))
    for k in range(n - 1, -1, -1):
        for layer in range(2):
            for i in range(m):
                values[layer, i] = cost_to_go[k + 1, layer, i] + grid_penalty[i]
        # an infeasible control costs its fuel + UNREACHABLE from every state: its minimum
        # per engine layer once per stage, the state loop runs over the feasible ones only
        infeasible = np.array([math.inf, math.inf])
        count = np.zeros(2, dtype=np.int64)
        for c in range(controls):
            layer = 1 if engine_on_columns[c] else 0
            if feasible[k, c]:
                power_term[layer, count[layer]] = 4.0 * resistance * battery_power[k, c] / cells
                fuel[layer, count[layer]] = fuel_cost[k, c]
                count[layer] += 1
            else:
                infeasible[layer] = min(infeasible[layer], fuel_cost[k, c] + unreachable)
        duration = stage_time[k]
        for i in range(first[k]):
            cost_to_go[k, 0, i] = unreachable
            cost_to_go[k, 1, i] = unreachable
        for i in prange(first[k], m):
            best_off = _best_of_layer(values[0], power_term[0], fuel[0], count[0], infeasible[0],
                                      grid[i], ocv_grid[i], grid[0], scale, duration, resistance, current_min,
                                      current_max, capacity_c, unreachable)
            best_on = _best_of_layer(values[1], power_term[1], fuel[1], count[1], infeasible[1],
                                     grid[i], ocv_grid[i], grid[0], scale, duration, resistance, current_min,
                                     current_max, capacity_c, unreachable)
            cost_to_go[k, 1, i] = min(best_off, best_on)                 # running: no start to pay
            cost_to_go[k, 0, i] = min(best_off, best_on + start_cost)


@njit(cache=True, nogil=True, inline='always')
def _best_of_layer(values, power_term, fuel, count, best, soc, ocv, grid0, scale, duration, resistance,
                   current_min, current_max, capacity_c, unreachable):
    """The least fuel + continuation over one engine layer's feasible controls from one state."""
    m = values.size
    half_conductance = 1.0 / (2.0 * resistance)
    duration_per_capacity = duration / capacity_c
    for u in range(count):
        future = unreachable
        disc = ocv * ocv - power_term[u]
        if disc >= 0.0:
            current = (ocv - math.sqrt(disc)) * half_conductance
            if current <= current_max and current >= current_min:
                x_next = soc - current * duration_per_capacity
                position = (x_next - grid0) * scale
                if position >= 0.0 and position <= m - 1:
                    index = min(int(position), m - 2)
                    w = position - index
                    low = values[index]
                    future = low + w * (values[index + 1] - low)
        best = min(best, fuel[u] + future)
    return best
