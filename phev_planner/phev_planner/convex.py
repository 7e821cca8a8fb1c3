"""Approach A: the SoC reference from a convex program (Sec. 3.1, Table 2).

Integer decisions are fixed beforehand: the gear by the heuristic of ``segments``, the
engine state by the threshold rule of Eq. 13 (on where T_d >= T_on, and wherever the
motor alone cannot meet the demand). T_on is then iterated until the optimal cost
converges (``optimise_threshold``: a scan over demand quantiles, refined by
golden-section search between the best scan point's neighbours; every solve's cost is
logged).

Two models, both built once with cvxpy Parameters for the engine state. On short routes
the re-solves of the threshold iteration reuse one parametrised (DPP) canonicalisation; on
long ones each solve is canonicalised with the values in place (``DPP_MAX_SEGMENTS``):
the parametrised canonicalisation of this program grows with the square of the segments
(743 segments: 5.2 s and 1.9 GB, against 0.15 s and no growth per direct solve):

- simplified (QCLP, state x = SoC): the whole electric path as Eq. 16,
  x_k+1 <= x_k + t_k (b0 T^2 + b1 T + b2)   (b0 <= 0: concave right-hand side);
- detailed (SOCP, state E = n Q (a0 x + a1)^2 / V_nom, Eq. 14): Eq. 15 derived from Eqs.
  8-11 for pack power P is

      dE/dt = -(a0 / (R Q)) (E - sqrt(E (E - 4 R Q P / V_nom)))

  (the paper prints n_c R Q P / V_nom inside the root; with E as defined in Eq. 14 the
  factor is 4, tested against Eqs. 8-11). The geometric mean is a rotated second-order
  cone: g^2 <= E (E - c P)  <=>  || (2 g, c P) ||_2 <= 2 E - c P, with c = 4 R Q / V_nom.

Fuel (Table 2 a) with the model's convex piecewise-affine fuel rate as an epigraph: a
variable f_k per segment with f_k >= c_f t_k e_on (s_j T_k + o_j) for every piece j
(one named constraint per piece), so the program stays an SOCP / QCLP.

Scaling: torque in units of 100 N m, power in kW, E in MJ, cost in EUR.
Electricity is priced by the energy it takes to recharge at the open-circuit voltage:
W(x) = n Q (a0 x^2 / 2 + a1 x); for the detailed model W is affine in E
(dW/dE = V_nom / (2 a0)), for the simplified one W = n Q Voc(x_mid) x.
Eq. 9 is used as written (P_bat = P_em + P_aux (2 - eta_pc)); Table 2 i) prints 1 - eta_pc.
"""

import math
import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from phev_core.errors import InputError
from phev_core.quasi_static import ELECTRICITY_PRICE_EUR_PER_KWH, FUEL_PRICE_EUR_PER_KG
from phev_planner.segments import segment_inputs

TORQUE_UNIT = 100.0      # N m per variable unit
POWER_UNIT = 1e3         # W per kW
ENERGY_UNIT = 1e6        # J per MJ
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
# Whole threshold iterations measured (detailed model): 142 segments 0.36 s with DPP, 0.61 s
# direct; 491 segments 3.8 s and 1.1 GB with DPP, 1.9 s and 0.26 GB direct; 743 segments
# 7.7 s and 2.2 GB with DPP, 2.7 s and 0.27 GB direct (process peak RSS).
DPP_MAX_SEGMENTS = 250


@dataclass
class ConvexSolution:
    method: str
    threshold_nm: float
    status: str
    cost_eur: float
    fuel_kg: float
    soc: np.ndarray              # N+1
    engine_on: np.ndarray        # N
    engine_torque: np.ndarray    # N, N m
    motor_torque: np.ndarray     # N, N m
    gear: np.ndarray             # N
    lambda0: float               # EUR per unit SoC (negative)
    solve_time_s: float
    solves: list = field(default_factory=list)   # (T_on, cost, status, seconds) of every solve


class ConvexPlanner:
    """Table 2 for one route, SoC window and model ('detailed' or 'simplified')."""

    def __init__(self, model, route, initial_soc, final_soc, method='detailed'):
        if method not in ('detailed', 'simplified'):
            raise ValueError(f"method must be 'detailed' or 'simplified', not {method!r}")
        self.model, self.route, self.method = model, route, method
        self.initial_soc, self.final_soc = initial_soc, final_soc
        v = model.vehicle
        self.vehicle = v
        self.inputs = inputs = segment_inputs(route, model)
        n = inputs.count
        g = inputs.gear - 1
        self.gear_gain = np.asarray(v.gear_efficiencies)[g] * np.asarray(v.gear_ratios)[g]   # eta_gb r_gb
        eta_f = model.final_drive_efficiency(inputs.wheel_torque)
        self.shaft_demand = inputs.wheel_torque / (eta_f * v.final_drive_ratio)              # N m
        motor_min, motor_max = model.motor_torque_limits(inputs.motor_speed)
        self.motor_max = motor_max
        self.engine_max = np.where(inputs.engine_usable, model.engine_max_torque(inputs.engine_speed), 0.0)
        t = inputs.time

        engine_torque = cp.Variable(n, name='engine_torque_100nm')
        motor_torque = cp.Variable(n, name='motor_torque_100nm')
        self.engine_torque, self.motor_torque = engine_torque, motor_torque
        fuel_price = FUEL_PRICE_EUR_PER_KG
        # the fuel rate's convex pieces per segment (phev_core.quasi_static): slopes s_j, offsets o_j
        piece_slopes, piece_offsets = model.fuel_pieces(inputs.engine_speed, self.engine_max)
        pieces = piece_slopes.shape[0]
        fuel_slope = cp.Parameter((pieces, n), name='fuel_slope_eur')    # c_f t_k s_j e_on, per 100 N m
        fuel_offset = cp.Parameter((pieces, n), name='fuel_offset_eur')  # c_f t_k o_j e_on
        engine_limit = cp.Parameter(n, nonneg=True, name='engine_limit_100nm')   # e_on T_max
        engine_gain = cp.Parameter(n, nonneg=True, name='engine_gain')           # e_on eta_gb r_gb
        self.fuel_slope, self.fuel_offset, self.engine_limit, self.engine_gain = (
            fuel_slope, fuel_offset, engine_limit, engine_gain)
        self._fuel_slope_base = fuel_price * t * piece_slopes * TORQUE_UNIT
        self._fuel_offset_base = fuel_price * t * piece_offsets

        electricity_eur_per_j = ELECTRICITY_PRICE_EUR_PER_KWH / 3.6e6
        fuel_cost = cp.Variable(n, name='fuel_cost_eur')       # epigraph of the convex fuel rate
        constraints = {
            **{f'fuel piece {j + 1} (a, Eq. 4)': fuel_cost >= cp.multiply(fuel_slope[j], engine_torque) + fuel_offset[j]
               for j in range(pieces)},
            'demand (b)': cp.multiply(engine_gain, engine_torque) + motor_torque >= self.shaft_demand / TORQUE_UNIT,
            'engine torque min (c)': engine_torque >= 0,
            'engine torque max (c)': engine_torque <= engine_limit,
            'motor torque min (d)': motor_torque >= motor_min / TORQUE_UNIT,
            'motor torque max (d)': motor_torque <= motor_max / TORQUE_UNIT,
        }
        a0, a1 = model.a0, model.a1
        charge_c = v.cell_capacity_c
        cells = v.cells_in_series
        if method == 'detailed':
            v_nom, resistance = v.cell_nominal_voltage, v.cell_resistance
            energy_of = lambda x: cells * charge_c * (a0 * x + a1) ** 2 / v_nom / ENERGY_UNIT   # Eq. 14, MJ
            state = cp.Variable(n + 1, name='battery_energy_mj')
            motor_power = cp.Variable(n, name='motor_power_kw')
            d0, d1, d2, d3 = model.motor_coefficients(inputs.motor_speed)
            aux_kw = v.auxiliary_battery_power() / POWER_UNIT
            battery_power = motor_power + aux_kw                                             # Eq. 9 (i)
            p_low, p_high = self._battery_power_limits()
            root_gain = 4.0 * resistance * charge_c / v_nom * POWER_UNIT / ENERGY_UNIT       # c, MJ per kW
            mean_root = cp.Variable(n, name='geometric_mean_mj')
            decay = t * a0 / (resistance * charge_c)                                         # 1/s * s
            constraints.update({
                'motor power (h)': motor_power >= cp.multiply(d0 * TORQUE_UNIT ** 2 / POWER_UNIT,
                                                              cp.square(motor_torque))
                + cp.multiply(d1 * TORQUE_UNIT / POWER_UNIT, motor_torque) + d2 / POWER_UNIT
                + cp.multiply(d3 * TORQUE_UNIT / POWER_UNIT, cp.abs(motor_torque)),         # conduction, d3 >= 0
                'battery power min (j)': battery_power >= p_low / POWER_UNIT,
                'battery power max (j)': battery_power <= p_high / POWER_UNIT,
                'geometric mean (k)': cp.SOC(2 * state[:-1] - root_gain * battery_power,
                                             cp.vstack([2 * mean_root, root_gain * battery_power]), axis=0),
                'energy dynamics (k)': state[1:] <= state[:-1] - cp.multiply(decay, state[:-1] - mean_root),
            })
            self._to_soc = lambda e: (np.sqrt(np.maximum(e, 0) * ENERGY_UNIT * v_nom / (cells * charge_c)) - a1) / a0
            self._state_per_soc = lambda x: 2 * cells * charge_c * a0 * (a0 * x + a1) / v_nom / ENERGY_UNIT
            electricity_per_state = electricity_eur_per_j * v_nom / (2 * a0) * ENERGY_UNIT   # EUR per MJ of E
        else:
            energy_of = lambda x: x
            state = cp.Variable(n + 1, name='soc')
            b0, b1, b2, b3 = model.simplified_coefficients(inputs.motor_speed)
            constraints['soc dynamics (h_s)'] = state[1:] <= state[:-1] + cp.multiply(t, cp.multiply(
                b0 * TORQUE_UNIT ** 2, cp.square(motor_torque)) + cp.multiply(b1 * TORQUE_UNIT, motor_torque) + b2
                + cp.multiply(b3 * TORQUE_UNIT, cp.abs(motor_torque)))                      # b3 <= 0: concave
            self._to_soc = lambda x: x
            self._state_per_soc = lambda x: np.ones_like(np.asarray(x, float))
            mid = 0.5 * (v.soc_min + v.soc_max)
            electricity_per_state = electricity_eur_per_j * cells * charge_c * (a0 * mid + a1)   # EUR per unit SoC
        self.state = state
        constraints.update({
            'state min (e)': state >= energy_of(v.soc_min),
            'state max (e)': state <= energy_of(v.soc_max),
            'initial state (f)': state[0] == energy_of(initial_soc),
            'final state (g)': state[-1] >= energy_of(final_soc),
        })
        self.constraints = constraints
        self.dynamics_key = 'energy dynamics (k)' if method == 'detailed' else 'soc dynamics (h_s)'
        # (a): fuel plus the price of the charge used
        objective = cp.Minimize(cp.sum(fuel_cost) + electricity_per_state * (state[0] - state[-1]))
        self.problem = cp.Problem(objective, list(constraints.values()))
        self._last = None       # (threshold, engine state, status) of the last solve

    def _battery_power_limits(self):
        """P_bat range over the SoC window (Eq. 7): discharge at the lowest OCV and the
        current limit, charge at the highest OCV."""
        v, model = self.vehicle, self.model
        low, _ = model.battery_power_limits(v.soc_max)
        _, high = model.battery_power_limits(v.soc_min)
        return float(low), float(high)

    def engine_state(self, threshold):
        """Eq. 13, plus the engine wherever the motor alone cannot meet the demand."""
        on = (self.inputs.wheel_torque >= threshold) | (self.shaft_demand > self.motor_max)
        return (on & self.inputs.engine_usable).astype(float)

    def solve(self, threshold):
        on = self.engine_state(threshold)
        self.fuel_slope.value = self._fuel_slope_base * on
        self.fuel_offset.value = self._fuel_offset_base * on
        self.engine_limit.value = self.engine_max / TORQUE_UNIT * on
        self.engine_gain.value = self.gear_gain * on
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():   # an inaccurate solution is reported by its status
                warnings.simplefilter('ignore', UserWarning)
                self.problem.solve(solver=cp.CLARABEL, ignore_dpp=self.inputs.count > DPP_MAX_SEGMENTS)
            status = self.problem.status
        except cp.error.SolverError as error:
            status = f'solver error: {error}'
        elapsed = time.perf_counter() - start
        self._last = (threshold, on, status)
        return on, status, elapsed

    def solution(self, threshold, solves, elapsed):
        if self._last is not None and self._last[0] == threshold:
            on, status, seconds = self._last[1], self._last[2], 0.0    # the variables hold this solve
        else:
            on, status, seconds = self.solve(threshold)
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            raise InputError('plan request', 'final_soc', self.final_soc,
                             f"{self.method} convex program is {status} for SoC {self.initial_soc} -> "
                             f"{self.final_soc} (T_on = {threshold:.0f} N m): final SoC unreachable or a "
                             f"segment's demand exceeds the powertrain")
        state = np.asarray(self.state.value)
        soc = np.asarray(self._to_soc(state))
        engine_torque = np.maximum(np.asarray(self.engine_torque.value) * TORQUE_UNIT, 0.0) * on
        motor_torque = np.asarray(self.motor_torque.value) * TORQUE_UNIT
        fuel = float(np.sum(self.inputs.time * self.model.fuel_rate(self.inputs.engine_speed, engine_torque) * on))
        dual = np.asarray(self.constraints[self.dynamics_key].dual_value)
        lambda0 = -float(dual[0]) * float(self._state_per_soc(self.initial_soc))
        return ConvexSolution(self.method, threshold, status, float(self.problem.value), fuel, soc, on.astype(bool),
                              engine_torque, motor_torque, self.inputs.gear.copy(), lambda0, elapsed + seconds, solves)

    def optimise_threshold(self, scan_points=8, refine_iterations=6, log=None):
        """Iterate T_on until the optimal cost converges: scan, then golden-section search."""
        positive = self.inputs.wheel_torque[self.inputs.wheel_torque > 0]
        top = float(positive.max()) if positive.size else 0.0
        candidates = np.unique(np.concatenate(([0.0], np.quantile(positive, np.linspace(0.2, 1.0, scan_points - 1))
                                               if positive.size else [], [top + 1.0])))
        solves, costs = [], {}
        total = 0.0

        def cost_at(threshold):
            nonlocal total
            if threshold in costs:
                return costs[threshold]
            _, status, seconds = self.solve(threshold)
            total += seconds
            value = float(self.problem.value) if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) else math.inf
            costs[threshold] = value
            solves.append((float(threshold), value, status, seconds))
            if log:
                log(f"{self.method}: T_on = {threshold:7.1f} N m -> cost {value:.4f} EUR ({status}, {seconds:.2f} s)")
            return value

        values = [cost_at(c) for c in candidates]
        best = int(np.argmin(values))
        low = candidates[max(best - 1, 0)]
        high = candidates[min(best + 1, len(candidates) - 1)]
        a, b = high - GOLDEN * (high - low), low + GOLDEN * (high - low)
        fa, fb = cost_at(a), cost_at(b)
        for _ in range(refine_iterations):
            if fa <= fb:
                high, b, fb = b, a, fa
                a = high - GOLDEN * (high - low)
                fa = cost_at(a)
            else:
                low, a, fa = a, b, fb
                b = low + GOLDEN * (high - low)
                fb = cost_at(b)
        # (if no threshold was feasible, solution() raises with the solver's status)
        return self.solution(min(costs, key=costs.get), solves, total)
