"""Approach B: the cost-to-go J(z, x) by dynamic programming (Sec. 3.2, Eq. 17).

Backward recursion over the route's N segments on a uniform SoC grid of M points:

    J_k(x) = min_u  t_k Pi(u) + Gamma(x_k+1) + J_k+1(x_k+1),   x_k+1 = x - t_k I(x, u) / Q

with controls u = gear x engine state x torque split: engine off (the motor meets the
demand), or engine on in any gear whose engine speed is within [idle, max] at one of
``torque_levels`` engine torques between 0 and full load, the motor taking the rest.
Integer decisions are part of the control, unlike the convex program.

The engine state is part of the DP state: J_k(x, e), e the engine state on entering
segment k (off at the start of the trip), and turning the engine on from off costs the
plant's restart fuel at the fuel price (the ECMS's delta; phev_core Engine), so the DP
prices starts as the car burns them. The cost-to-go served to the car is, per stage, the
layer of the engine state the optimal trajectory enters that stage with. Transitions use
the quasi-static model with the affine OCV in Eq. 10 (so the SoC dependence of the
current is kept). J_k+1 is interpolated linearly between grid points.

- Gamma: smooth soft constraint on SoC, kappa * (max(0, x_l - x)^2 + max(0, x - x_h)^2),
  on a grid that extends ``margin`` beyond [x_l, x_h]; beyond the grid a state is infeasible.
- Final cost: the price to recharge to the initial SoC, c_e (W(x_0) - W(x)) with
  W(x) = n Q (a0 x^2 / 2 + a1 x) (a credit above x_0); hard x_N >= x_f (infinite below).
- Demand scenarios (optional, the paper's Sec. 6 robustness): with ``scenario_inputs``
  (the segment demands of each training trip on the same segments) J_k is the mean over
  the scenarios of each one's least cost, the controller seeing the segment's demand
  before it chooses, instead of the cost on the mean route; the forward pass (the plan's
  SoC trajectory) still follows the mean route.
- Result: J as float32, (N+1) x M. States from which x_f cannot be reached (low SoC
  late on the route) are stored as a linear ramp of ``unreachable_slope`` (50 EUR per
  unit SoC) below the lowest reachable state, so the array stays finite and its SoC
  derivative keeps telling the ECMS to save charge there.
"""

import time
from dataclasses import dataclass

import numpy as np

from phev_core.components import cell_current_many
from phev_core.quasi_static import ELECTRICITY_PRICE_EUR_PER_KWH, FUEL_PRICE_EUR_PER_KG
from phev_planner import dp_core
from phev_planner.segments import segment_inputs

# Cost of a state from which x_f cannot be reached. A large finite number rather than
# inf keeps the recursion free of inf - inf and 0 * inf; so is anything above REACHABLE_LIMIT.
UNREACHABLE = 1e9
# Interpolating next to an unreachable grid point gives large finite values: any cost
# above this (far above the price of any trip) counts as unreachable too.
REACHABLE_LIMIT = 1e6


def engine_starts(engine_on):
    """Off-to-on switches of a per-segment engine state, the engine off before the first."""
    engine_on = np.asarray(engine_on, bool)
    return int(np.sum(engine_on & ~np.concatenate(([False], engine_on[:-1]))))


@dataclass
class DPSolution:
    soc_grid: np.ndarray          # M
    cost_to_go: np.ndarray        # (N+1) x M float32 (None: solved with store False)
    soc: np.ndarray               # N+1, optimal trajectory from the initial SoC
    engine_on: np.ndarray         # N
    gear: np.ndarray              # N
    engine_torque: np.ndarray     # N
    motor_torque: np.ndarray      # N
    cost_eur: float               # J_0(x_0) (interpolated) = optimal cost
    forward_cost_eur: float       # cost of the forward pass along the optimal policy
    fuel_kg: float                # including the restart fuel
    engine_starts: int
    solve_time_s: float
    controls_per_stage: int
    cost_to_go_by_engine_state: np.ndarray = None   # (N+1) x 2 x M float64, engine off / on (unstored ramps)
    battery_power: np.ndarray = None                # N, of the chosen controls
    inverter_idle: np.ndarray = None                # N, a zero motor torque command (physics that have it)


class ModelPhysics:
    """The stage physics of the planning DP: the quasi-static model of Sec. 2 (convex fuel
    fit, Eq. 3 motor power, Eq. 9 aux, Eq. 10 with the affine OCV of Eq. 8). A DP takes
    its physics from an object with ``ocv``, ``stored_energy``, ``cell_current`` and
    ``controls`` (phev_planner.plant_physics has the plant's)."""

    def __init__(self, model):
        self.model = model

    def ocv(self, soc):
        return self.model.a0 * soc + self.model.a1

    def stored_energy(self, soc):
        """n Q times the integral of the OCV from 0 to ``soc`` [J]."""
        v, a0, a1 = self.model.vehicle, self.model.a0, self.model.a1
        return v.cells_in_series * v.cell_capacity_c * (0.5 * a0 * soc * soc + a1 * soc)

    def cell_current(self, battery_power, soc):
        v = self.model.vehicle
        return cell_current_many(self.ocv(soc), battery_power, v.cells_in_series, v.cell_resistance)

    def controls(self, inp, torque_levels):
        """Per segment: engine on/off, gear, engine and motor torque, feasibility, fuel rate and
        cost, battery power."""
        model, v = self.model, self.model.vehicle
        n = inp.count
        ratios, efficiencies = np.asarray(v.gear_ratios), np.asarray(v.gear_efficiencies)
        eta_f = model.final_drive_efficiency(inp.wheel_torque)
        shaft = inp.wheel_torque / (eta_f * v.final_drive_ratio)
        motor_min, motor_max = model.motor_torque_limits(inp.motor_speed)
        levels = np.linspace(0.0, 1.0, torque_levels)
        on, gear, t_ice, t_em, feasible = [], [], [], [], []
        # engine off: the motor meets the demand; braking beyond its limit goes to the brakes
        off_em = np.maximum(shaft, motor_min)
        on.append(np.zeros(n)); gear.append(inp.gear.astype(float)); t_ice.append(np.zeros(n)); t_em.append(off_em)
        feasible.append(off_em <= motor_max)
        engine_speeds = []
        engine_speeds.append(np.zeros(n))
        for g in range(len(ratios)):
            speed = inp.motor_speed * ratios[g]
            usable = (speed >= v.engine_idle_speed) & (speed <= v.engine_max_torque.x[-1])
            full = np.where(usable, model.engine_max_torque(speed), 0.0)
            for level in levels:
                engine_torque = level * full
                motor_torque = shaft - efficiencies[g] * ratios[g] * engine_torque
                braking = inp.wheel_torque < 0
                motor_torque = np.where(braking, np.maximum(motor_torque, motor_min), motor_torque)
                ok = usable & (motor_torque >= motor_min - 1e-9) & (motor_torque <= motor_max + 1e-9)
                on.append(np.ones(n)); gear.append(np.full(n, g + 1.0)); t_ice.append(engine_torque)
                t_em.append(motor_torque); feasible.append(ok); engine_speeds.append(speed)
        on, gear, t_ice, t_em = (np.array(a).T for a in (on, gear, t_ice, t_em))     # N x C
        feasible = np.array(feasible).T
        engine_speed = np.array(engine_speeds).T
        fuel_rate = np.where(on > 0, model.fuel_rate(engine_speed, t_ice), 0.0)
        motor_power = model.motor_power(inp.motor_speed[:, None], t_em)
        battery_power = model.battery_power(motor_power)
        return dict(on=on, gear=gear.astype(int), engine_torque=t_ice, motor_torque=t_em, feasible=feasible,
                    fuel_cost=FUEL_PRICE_EUR_PER_KG * inp.time[:, None] * fuel_rate, fuel_rate=fuel_rate,
                    battery_power=battery_power)


class DPProblem:
    def __init__(self, model, route, initial_soc, final_soc, soc_points=400, torque_levels=32, margin=0.02,
                 kappa=1e4, infeasible_cost=100.0, unreachable_slope=50.0, inputs=None, soc_range=None,
                 physics=None, reachable_band=False, prune_dominated=False, scenario_inputs=None):
        self.model, self.route = model, route
        self.initial_soc, self.final_soc = initial_soc, final_soc
        v = model.vehicle
        self.vehicle = v
        self.inputs = segment_inputs(route, model) if inputs is None else inputs
        # the grid spans the SoC window (or ``soc_range``, where the states of interest lie) plus the margin
        low, high = (v.soc_min, v.soc_max) if soc_range is None else soc_range
        self.grid = np.linspace(low - margin, high + margin, soc_points)
        self.kappa, self.infeasible_cost, self.unreachable_slope = kappa, infeasible_cost, unreachable_slope
        self.grid_penalty = self.penalty(self.grid)
        self.physics = ModelPhysics(model) if physics is None else physics
        self.controls = self.physics.controls(self.inputs, torque_levels)
        self.reachable_band = reachable_band
        self.start_cost = FUEL_PRICE_EUR_PER_KG * model.start_fuel_kg
        self.engine_on_columns = self.controls['on'][0] > 0      # control c runs the engine (same every stage)
        if prune_dominated:
            self.controls['feasible'] = self._undominated()
        self.scenario_inputs = list(scenario_inputs) if scenario_inputs is not None else None
        if self.scenario_inputs is not None:
            if reachable_band or prune_dominated:
                raise ValueError('demand scenarios: the reachable band and the pruning hold for one demand only')
            for inputs in self.scenario_inputs:
                if not np.array_equal(inputs.positions_m, self.inputs.positions_m):
                    raise ValueError('demand scenarios must have the route\'s segments')
            self.scenario_controls = [self.physics.controls(inputs, torque_levels) for inputs in self.scenario_inputs]

    @property
    def controls_per_stage(self):
        return self.controls['on'].shape[1]

    def recharge_cost(self, soc):
        energy = self.physics.stored_energy
        return ELECTRICITY_PRICE_EUR_PER_KWH / 3.6e6 * (energy(self.initial_soc) - energy(soc))

    def penalty(self, soc):
        v = self.vehicle
        return self.kappa * (np.maximum(0.0, v.soc_min - soc) ** 2 + np.maximum(0.0, soc - v.soc_max) ** 2)

    def next_soc(self, k, soc):
        """x_k+1 for states ``soc`` (shape (..., 1)) and every control of stage k; NaN if infeasible."""
        v = self.vehicle
        current = self.physics.cell_current(self.controls['battery_power'][k], soc)
        # NaN (beyond the cells' power) fails both comparisons
        ok = (current <= v.cell_current_max) & (current >= v.cell_current_min) & self.controls['feasible'][k]
        return np.where(ok, soc - self.inputs.time[k] * current / v.cell_capacity_c, np.nan)

    def interpolate(self, values, soc):
        """Linear interpolation of ``values`` (on the grid) at ``soc``; UNREACHABLE outside
        the grid or at NaN (an infeasible transition)."""
        grid = self.grid
        position = (soc - grid[0]) * (1.0 / (grid[1] - grid[0]))
        inside = (position >= 0.0) & (position <= len(grid) - 1)        # False at NaN
        position = np.where(inside, position, 0.0)
        index = np.minimum(position.astype(np.intp), len(grid) - 2)
        w = position - index
        low = values[index]
        result = low + w * (values[index + 1] - low)
        return np.where(inside, result, UNREACHABLE)

    def stage_costs(self, k, soc, next_values, engine_was_on):
        """Cost of every control from states ``soc`` (column vector) at stage k, entering
        it with the engine on (``engine_was_on``) or off; ``next_values`` = (J_k+1(., off),
        J_k+1(., on)), each control continuing in the layer of its own engine state.

        Gamma(x_k+1) + J_k+1(x_k+1) is interpolated as one function on the grid (the
        penalty is quadratic, so this costs at most kappa dx^2 / 8 = 3e-5 EUR per stage
        at M = 400, and saves a pass over the M x C array)."""
        x_next = self.next_soc(k, soc)
        return self._continuation(k, x_next, next_values) + self._start_costs(engine_was_on), x_next

    def _continuation(self, k, x_next, next_values):
        on = self.engine_on_columns
        future = np.empty(x_next.shape)
        future[:, ~on] = self.interpolate(next_values[0] + self.grid_penalty, x_next[:, ~on])
        future[:, on] = self.interpolate(next_values[1] + self.grid_penalty, x_next[:, on])
        return self.controls['fuel_cost'][k] + future

    def _start_costs(self, engine_was_on):
        return 0.0 if engine_was_on else np.where(self.engine_on_columns, self.start_cost, 0.0)

    def solve(self, store=True):
        """The cost-to-go and the optimal trajectory; ``store`` False: without the float32
        cost-to-go a plan serves (DPSolution.cost_to_go None), for a DP whose trajectory is
        all that is wanted (the hindsight bound)."""
        start = time.perf_counter()
        n, grid = self.inputs.count, self.grid
        final = np.where(grid >= self.final_soc - 1e-12, self.recharge_cost(grid), UNREACHABLE)
        cost_to_go = np.empty((n + 1, 2, len(grid)))          # stage, engine state (off, on), SoC
        cost_to_go[n] = final
        v = self.vehicle
        # (segment inputs, their controls) of each demand scenario: the route's own, or the trips'
        scenarios = ([(self.inputs, self.controls)] if self.scenario_inputs is None
                     else list(zip(self.scenario_inputs, self.scenario_controls)))
        stacked = lambda name: np.ascontiguousarray([controls[name] for _, controls in scenarios])
        # the recursion itself is compiled (dp_core.backward); stage_costs is its array form
        dp_core.backward(cost_to_go, grid, self.grid_penalty, stacked('battery_power'), stacked('feasible'),
                         stacked('fuel_cost'),
                         np.ascontiguousarray([inputs.time for inputs, _ in scenarios], dtype=float),
                         self.engine_on_columns,
                         np.ascontiguousarray(self.physics.ocv(grid), dtype=float), self._first_states(),
                         float(v.cells_in_series), v.cell_resistance, v.cell_current_min,
                         v.cell_current_max, v.cell_capacity_c, self.start_cost, UNREACHABLE)
        elapsed = time.perf_counter() - start
        return self._finish(cost_to_go, elapsed, store)

    def _undominated(self):
        """The feasible controls no other control of the same engine state beats in both fuel
        and battery power. Such a control can never be the better choice where the
        cost-to-go does not rise with SoC (less power: less current at every SoC, so a
        higher next SoC): true on the bound's grid except within a stage's charge of its
        top, where a higher next SoC can leave the grid (the bound starts 0.05 below it)."""
        c = self.controls
        feasible = c['feasible'].copy()
        fuel, power = c['fuel_cost'], c['battery_power']
        for layer in (self.engine_on_columns, ~self.engine_on_columns):
            columns = np.flatnonzero(layer)
            for k in range(self.inputs.count):
                usable = columns[feasible[k, columns]]
                if usable.size < 2:
                    continue
                order = usable[np.lexsort((power[k, usable], fuel[k, usable]))]     # by fuel, then power
                ordered_power = power[k, order]
                best_before = np.minimum.accumulate(np.concatenate(([np.inf], ordered_power[:-1])))
                feasible[k, order[ordered_power >= best_before]] = False
        return feasible

    def _first_states(self):
        """Per stage, the first grid index the recursion evaluates: every state, or with
        ``reachable_band`` only those from which x_f can still be reached (x_k >= x_f
        minus the most charge the remaining stages can add, each stage's at the lowest OCV
        of the grid, where a charging power moves the SoC most, less two grid points). Below
        that the cost-to-go is UNREACHABLE, which it would be anyway: the band changes no
        value. (A band of the states reachable from x_0 is not exact this way: the linear
        interpolation next to its edge reads the states outside it, one grid point further
        each stage.)"""
        n, m = self.inputs.count, len(self.grid)
        if not self.reachable_band:
            return np.zeros(n, np.int64)
        v = self.vehicle
        power = np.where(self.controls['feasible'], self.controls['battery_power'], np.inf)
        ocv = float(np.min(self.physics.ocv(self.grid)))
        current = np.nan_to_num(cell_current_many(ocv, np.min(power, axis=1), v.cells_in_series, v.cell_resistance),
                                nan=v.cell_current_min)
        rise = self.inputs.time * np.maximum(-np.clip(current, v.cell_current_min, v.cell_current_max), 0.0) \
            / v.cell_capacity_c
        low = self.final_soc - np.cumsum(rise[::-1])[::-1]          # stage k's charge to the end
        step = self.grid[1] - self.grid[0]
        return np.clip(np.floor((low - self.grid[0]) / step).astype(np.int64) - 2, 0, m - 1)

    def forward(self, cost_to_go):
        """Follow the optimal policy from the initial SoC with the engine off (exact states,
        no grid snapping). Returns the SoC, the chosen controls, the engine state entering
        each stage, and the total cost."""
        n = self.inputs.count
        soc = np.empty(n + 1)
        soc[0] = self.initial_soc
        chosen = np.empty(n, dtype=int)
        entering = np.zeros(n + 1, dtype=int)
        total = 0.0
        for k in range(n):
            costs, x_next = self.stage_costs(k, np.array([[soc[k]]]), cost_to_go[k + 1], entering[k])
            best = int(np.argmin(costs[0]))
            if costs[0, best] >= REACHABLE_LIMIT:
                raise ValueError(f'no feasible control at segment {k} ({self.inputs.positions_m[k]:.0f} m) '
                                 f'from SoC {soc[k]:.4f}')
            chosen[k] = best
            soc[k + 1] = x_next[0, best]
            entering[k + 1] = int(self.engine_on_columns[best])
            started = entering[k + 1] and not entering[k]
            total += self.controls['fuel_cost'][k, best] + (self.start_cost if started else 0.0) \
                + float(self.penalty(soc[k + 1]))
        total += float(self.recharge_cost(soc[-1]))
        return soc, chosen, entering, total

    def _finish(self, cost_to_go, elapsed, store=True):
        n = self.inputs.count
        if self.interpolate(cost_to_go[0, 0], np.array(self.initial_soc)) >= REACHABLE_LIMIT:
            raise ValueError(f'final SoC {self.final_soc} cannot be reached from {self.initial_soc} on this route '
                             f'({self.inputs.positions_m[-1] / 1000:.2f} km)')
        soc, chosen, entering, forward_cost = self.forward(cost_to_go)
        rows = np.arange(n)
        pick = lambda name: self.controls[name][rows, chosen]
        engine_on = pick('on') > 0
        starts = engine_starts(engine_on)
        fuel = float(np.sum(self.inputs.time * pick('fuel_rate'))) + starts * self.model.start_fuel_kg
        # per stage, the layer of the engine state the optimal trajectory enters it with
        stored = self._store(cost_to_go[np.arange(n + 1), entering]) if store else None
        return DPSolution(
            soc_grid=self.grid.astype(np.float32), cost_to_go=stored, soc=soc, engine_on=engine_on,
            gear=pick('gear'), engine_torque=pick('engine_torque'), motor_torque=pick('motor_torque'),
            cost_eur=float(self.interpolate(cost_to_go[0, 0], np.array(self.initial_soc))),  # < UNREACHABLE: forward ok
            forward_cost_eur=forward_cost, fuel_kg=fuel, engine_starts=starts, solve_time_s=elapsed,
            controls_per_stage=self.controls_per_stage, cost_to_go_by_engine_state=cost_to_go,
            battery_power=pick('battery_power'),
            inverter_idle=pick('inverter_idle') if 'inverter_idle' in self.controls else np.zeros(n, bool))

    def _store(self, cost_to_go):
        """float32 J with unreachable states (below the reachable SoC of each row) continued as
        a steep linear ramp, ``unreachable_slope`` EUR per unit SoC, from the lowest reachable
        state: the array stays finite and its SoC derivative tells an ECMS to save charge."""
        stored = cost_to_go.copy()
        reachable = cost_to_go < REACHABLE_LIMIT
        fallback = cost_to_go[reachable].max() + self.infeasible_cost if reachable.any() else self.infeasible_cost
        for k in range(stored.shape[0]):
            row = reachable[k]
            if not row.any():
                stored[k] = fallback
                continue
            first = int(np.argmax(row))
            below = np.arange(first)
            stored[k, below] = cost_to_go[k, first] + self.unreachable_slope * (self.grid[first] - self.grid[below])
            above = ~row
            above[:first] = False
            stored[k, above] = fallback      # unreachable above (rare: cannot shed charge)
        return stored.astype(np.float32)

    def evaluate(self, engine_on, gear, engine_torque, motor_torque):
        """Cost of a given control sequence under this DP's model (exact states, same costs).

        Returns (cost, soc trajectory); inf if a step is infeasible or x_N < x_f. The
        engine is off before the first segment; every off-to-on switch pays the start cost.
        """
        v, model, inp = self.vehicle, self.model, self.inputs
        n = inp.count
        speed = inp.motor_speed * np.asarray(v.gear_ratios)[np.asarray(gear) - 1]
        fuel = np.where(engine_on, model.fuel_rate(speed, engine_torque), 0.0)
        power = model.battery_power(model.motor_power(inp.motor_speed, motor_torque))
        soc = np.empty(n + 1)
        soc[0] = self.initial_soc
        total = engine_starts(engine_on) * self.start_cost
        for k in range(n):
            current = float(cell_current_many(model.a0 * soc[k] + model.a1, power[k], v.cells_in_series,
                                              v.cell_resistance))
            if not np.isfinite(current):
                return np.inf, soc
            soc[k + 1] = soc[k] - inp.time[k] * current / v.cell_capacity_c
            total += FUEL_PRICE_EUR_PER_KG * inp.time[k] * fuel[k] + float(self.penalty(soc[k + 1]))
        if soc[-1] < self.final_soc - 1e-9:
            return np.inf, soc
        return total + float(self.recharge_cost(soc[-1])), soc
