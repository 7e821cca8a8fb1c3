"""The DP's backward recursion (Sec. 3.2, Eq. 17) compiled (numba, threads over the SoC
grid): the per-stage work of ``DPProblem.solve`` (phev_planner.dp documents the method)
in one fused loop per state instead of several passes over grid x control arrays.

Arithmetic follows the array code it replaced term by term: the cell current in
``cell_current_many``'s form, the interpolation of ``DPProblem.interpolate``, infeasible
or off-grid transitions at UNREACHABLE, so the cost-to-go is the same to the last bit.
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
    usable = np.empty(controls, dtype=np.int64)
    power_term = np.empty(controls)
    for k in range(n - 1, -1, -1):
        for layer in range(2):
            for i in range(m):
                values[layer, i] = cost_to_go[k + 1, layer, i] + grid_penalty[i]
        # an infeasible control costs its fuel + UNREACHABLE from every state: its minimum
        # per engine layer once per stage, the state loop runs over the feasible ones only
        infeasible_off, infeasible_on = math.inf, math.inf
        count = 0
        for c in range(controls):
            if feasible[k, c]:
                usable[count] = c
                power_term[count] = 4.0 * resistance * battery_power[k, c] / cells
                count += 1
            elif engine_on_columns[c]:
                infeasible_on = min(infeasible_on, fuel_cost[k, c] + unreachable)
            else:
                infeasible_off = min(infeasible_off, fuel_cost[k, c] + unreachable)
        duration = stage_time[k]
        for i in range(first[k]):
            cost_to_go[k, 0, i] = unreachable
            cost_to_go[k, 1, i] = unreachable
        for i in prange(first[k], m):
            soc = grid[i]
            ocv = ocv_grid[i]
            best_off, best_on = infeasible_off, infeasible_on
            for u in range(count):
                c = usable[u]
                future = unreachable
                disc = ocv * ocv - power_term[u]
                if disc >= 0.0:
                    current = (ocv - math.sqrt(disc)) / (2.0 * resistance)
                    if current <= current_max and current >= current_min:
                        x_next = soc - duration * current / capacity_c
                        position = (x_next - grid[0]) * scale
                        if position >= 0.0 and position <= m - 1:
                            index = min(int(position), m - 2)
                            w = position - index
                            layer = 1 if engine_on_columns[c] else 0
                            low = values[layer, index]
                            future = low + w * (values[layer, index + 1] - low)
                cost = fuel_cost[k, c] + future
                if engine_on_columns[c]:
                    best_on = min(best_on, cost)
                else:
                    best_off = min(best_off, cost)
            cost_to_go[k, 1, i] = min(best_off, best_on)                 # running: no start to pay
            cost_to_go[k, 0, i] = min(best_off, best_on + start_cost)
