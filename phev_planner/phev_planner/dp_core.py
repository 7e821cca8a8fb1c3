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

Each layer's controls are tried in order of fuel, and a state stops at the first control
whose fuel plus the least continuation it could reach already exceeds the best found:
the most a stage can charge bounds the next SoC from above, and no continuation is below
the least of J_k+1 + Gamma up to that SoC. The controls skipped cannot be the minimum, so
the cost-to-go is the same to the bit (checked on two whole trips against the kernel
without the test; tests/test_compiled_core.py checks every stage against the array form).
"""

import math

import numpy as np
from numba import njit, prange


@njit(cache=True, parallel=True, nogil=True)
def backward(cost_to_go, grid, grid_penalty, battery_power, feasible, fuel_cost, stage_time, engine_on_columns,
             ocv_grid, first, cells, resistance, current_min, current_max, capacity_c, start_cost, unreachable):
    """Fill cost_to_go[k] (k = N-1 .. 0; (N+1) x 2 x M, engine off/on layers) from
    cost_to_go[N] (the final cost, set by the caller): the grid points from first[k] up
    (those below UNREACHABLE); ``ocv_grid`` the cell OCV at each grid point.

    The controls' arrays are per demand scenario, S x N x C (``stage_time`` S x N): J_k is
    the mean over the scenarios of the least cost in each, the controller seeing the
    segment's demand before it chooses (one scenario: the plain recursion, to the bit)."""
    scenarios, n, controls = battery_power.shape
    m = grid.size
    scale = 1.0 / (grid[1] - grid[0])
    values = np.empty((2, m))
    least_up_to = np.empty((2, m))          # least of values[layer, 0..j]
    # per stage and scenario, the feasible controls of each engine layer (off: 0, on: 1) and their terms
    power_term = np.empty((scenarios, 2, controls))
    fuel = np.empty((scenarios, 2, controls))
    infeasible = np.empty((scenarios, 2))
    charging = np.empty((scenarios, 2))     # the least power term of each layer
    count = np.zeros((scenarios, 2), dtype=np.int64)
    for k in range(n - 1, -1, -1):
        for layer in range(2):
            least = math.inf
            for i in range(m):
                values[layer, i] = cost_to_go[k + 1, layer, i] + grid_penalty[i]
                least = min(least, values[layer, i])
                least_up_to[layer, i] = least
        for s in range(scenarios):
            # an infeasible control costs its fuel + UNREACHABLE from every state: its minimum
            # per engine layer once per stage, the state loop runs over the feasible ones only
            for layer in range(2):
                infeasible[s, layer] = math.inf
                charging[s, layer] = math.inf
                count[s, layer] = 0
            for c in range(controls):
                layer = 1 if engine_on_columns[c] else 0
                if feasible[s, k, c]:
                    j = count[s, layer]
                    power_term[s, layer, j] = 4.0 * resistance * battery_power[s, k, c] / cells
                    fuel[s, layer, j] = fuel_cost[s, k, c]
                    charging[s, layer] = min(charging[s, layer], power_term[s, layer, j])
                    count[s, layer] += 1
                else:
                    infeasible[s, layer] = min(infeasible[s, layer], fuel_cost[s, k, c] + unreachable)
            for layer in range(2):                              # in order of fuel
                used = count[s, layer]
                order = np.argsort(fuel[s, layer, :used])
                fuel[s, layer, :used] = fuel[s, layer, order]
                power_term[s, layer, :used] = power_term[s, layer, order]
        for i in range(first[k]):
            cost_to_go[k, 0, i] = unreachable
            cost_to_go[k, 1, i] = unreachable
        for i in prange(first[k], m):
            running, stopped = 0.0, 0.0
            for s in range(scenarios):
                best_off = _best_of_layer(values[0], least_up_to[0], power_term[s, 0], fuel[s, 0], count[s, 0],
                                          infeasible[s, 0], charging[s, 0], grid[i], ocv_grid[i], grid[0], scale,
                                          stage_time[s, k], resistance, current_min, current_max, capacity_c,
                                          unreachable)
                best_on = _best_of_layer(values[1], least_up_to[1], power_term[s, 1], fuel[s, 1], count[s, 1],
                                         infeasible[s, 1], charging[s, 1], grid[i], ocv_grid[i], grid[0], scale,
                                         stage_time[s, k], resistance, current_min, current_max, capacity_c,
                                         unreachable)
                running += min(best_off, best_on)                  # running: no start to pay
                stopped += min(best_off, best_on + start_cost)
            cost_to_go[k, 1, i] = running / scenarios
            cost_to_go[k, 0, i] = stopped / scenarios


# A continuation is an interpolation between two values, so never below the lesser but
# for rounding (1e-16 of costs of order 1 EUR): the skip test keeps this much in hand.
SKIP_SLACK_EUR = 1e-9


@njit(cache=True, nogil=True, inline='always')
def _best_of_layer(values, least_up_to, power_term, fuel, count, best, charging, soc, ocv, grid0, scale, duration,
                   resistance, current_min, current_max, capacity_c, unreachable):
    """The least fuel + continuation over one engine layer's feasible controls (in order
    of fuel) from one state; ``charging`` the least power term of the layer."""
    m = values.size
    half_conductance = 1.0 / (2.0 * resistance)
    duration_per_capacity = duration / capacity_c
    # the highest next SoC any control reaches: at the least power (the most charge), the
    # current being monotone in the power; every continuation is at least this least value
    floor = unreachable
    disc = ocv * ocv - charging
    if disc >= 0.0:
        highest = (soc - (ocv - math.sqrt(disc)) * half_conductance * duration_per_capacity - grid0) * scale
        if highest >= 0.0:
            floor = min(unreachable, least_up_to[min(int(highest) + 2, m - 1)])
    for u in range(count):
        if fuel[u] + floor - SKIP_SLACK_EUR > best:
            break                                   # this and every control after it cost more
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
