"""The ECMS torque split of the paper's Sec. 5.1 (Eq. 19).

At each 100 Hz step, for the driver's wheel-torque demand and the gear the plant
reports, minimise

    h_s Pi(u) + lambda (x_i+1(u) - x_i) + delta max(0, e_on - e_on,prev)

over the feasible set of the quasi-static model (engine and motor torque limits, battery
current limits through Eq. 10, SoC limits). u = engine on/off and the engine/motor split;
the gear is not a decision (the plant's gearbox chooses it, as in the paper).

The split is exact: with the engine on, T_em = T_shaft - g T_ice (g = eta_gb r_gb), the
fuel cost is convex piecewise affine in T_ice (the model's envelope of the fuel map) and
lambda (x_i+1 - x_i) = |lambda| h_s I / Q (lambda <= 0) is convex in T_ice (I convex
increasing in P_bat, P_bat convex quadratic in T_em). The (right) derivative d/dT_ice is
increasing, so the minimiser on the feasible interval is the interval's end where the
derivative has no sign change there, else where it crosses zero: a kink of the fuel
envelope, or a root inside one of its pieces, found by the Illinois variant of regula
falsi to 0.01 N m (the piece is found first, one derivative evaluation per kink).

Engine on/off is decided every ``decision_period`` (2 s, 0.5 Hz, as in the paper) by
comparing the best "on" and "off" costs over that period, the start penalty delta added
to "on" when the engine is off (delta = the plant's restart fuel at the fuel price, so
the ECMS prices a start as the car burns it; not a tuning knob); the decision is held until the next one, except that the
engine is switched on at once when the motor alone cannot meet the demand (and off when
the engine cannot run in the reported gear).

Plain floats throughout: this runs at 100 Hz.
"""

import math
from dataclasses import dataclass

from phev_core.components import battery_power_limits, cell_current
from phev_core.quasi_static import FUEL_PRICE_EUR_PER_KG


@dataclass(frozen=True)
class Split:
    engine_on: bool
    engine_torque: float
    motor_torque: float
    cost: float          # Eq. 19 without the start penalty, EUR for one step
    feasible: bool


class ECMS:
    def __init__(self, model, step_s=0.01, decision_period_s=2.0):
        self.scalar = scalar = model.scalar()
        self.step_s = step_s
        self.start_penalty = FUEL_PRICE_EUR_PER_KG * model.start_fuel_kg
        self.decision_period = decision_period_s
        v = model.vehicle
        self.fuel_price = FUEL_PRICE_EUR_PER_KG
        self.final_drive_ratio, self.final_drive_efficiency = v.final_drive_ratio, v.final_drive_efficiency
        self.gear_ratios, self.gear_efficiencies = list(v.gear_ratios), list(v.gear_efficiencies)
        self.idle_speed, self.engine_top_speed = v.engine_idle_speed, float(v.engine_max_torque.x[-1])
        self.cells, self.resistance, self.capacity = v.cells_in_series, v.cell_resistance, v.cell_capacity_c
        self.current_min, self.current_max = v.cell_current_min, v.cell_current_max
        self.soc_min, self.soc_max = v.soc_min, v.soc_max
        self.aux = scalar.aux_battery_power
        self.a0, self.a1 = scalar.a0, scalar.a1
        self.engine_on = False
        self.next_decision = 0.0

    # --- pieces of Eq. 19 ----------------------------------------------------------
    def _battery(self, motor_power, ocv):
        """Cell current for a motor electric power; None beyond the cells' maximum power."""
        return cell_current(ocv, motor_power + self.aux, self.cells, self.resistance)

    def _motor_range(self, motor_speed, soc, ocv, d0, d1, d2):
        """Motor torque range from its map limits and the battery's current and SoC limits
        (as the plant enforces them: no motor discharge at soc_min, no charging at soc_max)."""
        t_min = self.scalar.motor_min_torque(motor_speed)
        t_max = self.scalar.motor_max_torque(motor_speed)
        p_low, p_high = battery_power_limits(ocv, self.cells, self.resistance, self.current_min, self.current_max)
        p_low, p_high = p_low - self.aux, p_high - self.aux
        if soc <= self.soc_min:
            p_high = min(p_high, 0.0)
        if soc >= self.soc_max:
            p_low = max(p_low, -self.aux)
        # P(T) = d0 T^2 + d1 T + d2 rises with T over the motor's range (its vertex lies far
        # on the generating side), so each power limit bounds T by the right-hand root
        upper = self.scalar.motor_torque_at_power(d0, d1, d2, p_high)
        # no root: even the least-power torque exceeds the discharge limit (take it), or
        # every torque draws more than the charging limit (no bound)
        t_max = min(t_max, -d1 / (2.0 * d0) if upper is None else upper)
        lower = self.scalar.motor_torque_at_power(d0, d1, d2, p_low)
        if lower is not None:
            t_min = max(t_min, lower)
        return t_min, t_max

    def best_split(self, demand, motor_speed, gear, soc, lam, engine_on):
        """Minimise Eq. 19 (without the start penalty) for a fixed engine state."""
        h = self.step_s
        eta_f = self.final_drive_efficiency if demand >= 0.0 else 1.0 / self.final_drive_efficiency
        shaft = demand / (eta_f * self.final_drive_ratio)
        d0, d1, d2 = (d(motor_speed) for d in self.scalar.d)
        ocv = self.a0 * soc + self.a1
        t_min, t_max = self._motor_range(motor_speed, soc, ocv, d0, d1, d2)
        weight = -lam * h / self.capacity           # EUR per A of cell current (>= 0 for lam <= 0)
        if not engine_on:
            # beyond the regen limit the friction brakes take the rest of a braking demand
            motor = t_max if shaft > t_max else t_min if shaft < t_min else shaft
            feasible = shaft <= t_max + 1e-9
            current = self._battery((d0 * motor + d1) * motor + d2, ocv)
            if current is None:
                return Split(False, 0.0, motor, math.inf, False)
            return Split(False, 0.0, motor, weight * current, feasible)

        ratio = self.gear_ratios[gear - 1]
        engine_speed = motor_speed * ratio
        if engine_speed < self.idle_speed and gear == 1:
            engine_speed = self.idle_speed          # launch with a slipping clutch (as the plant does)
        if not self.idle_speed <= engine_speed <= self.engine_top_speed:
            return Split(True, 0.0, 0.0, math.inf, False)
        gain = self.gear_efficiencies[gear - 1] * ratio
        e_max = self.scalar.engine_max_torque(engine_speed)
        # feasible engine torques: [0, e_max] and motor torque within [t_min, t_max]
        low = max(0.0, (shaft - t_max) / gain)
        high = min(e_max, (shaft - t_min) / gain)
        fuel_rate = self.scalar.fuel_rate
        if low > high + 1e-9:
            # beyond the powertrain: full engine and motor torque, the rest is a shortfall; or,
            # braking beyond the regen limit with the engine on: idle engine, the brakes help
            engine, motor = (e_max, t_max) if shaft > 0.0 else (0.0, t_min)
            current = self._battery((d0 * motor + d1) * motor + d2, ocv)
            if current is None:
                return Split(True, engine, motor, math.inf, False)
            cost = self.fuel_price * h * fuel_rate(engine_speed, engine) + weight * current
            return Split(True, engine, motor, cost, shaft <= 0.0)
        if weight <= 0.0:
            engine = low                            # charge is free: least fuel
        else:
            engine = self._minimise(shaft, gain, engine_speed, weight, low, high, ocv, d0, d1, d2)
        motor = shaft - gain * engine
        current = self._battery((d0 * motor + d1) * motor + d2, ocv)
        if current is None:
            return Split(True, engine, motor, math.inf, False)
        fuel = self.fuel_price * h * fuel_rate(engine_speed, engine)
        return Split(True, engine, motor, fuel + weight * current, True)

    def _battery_term(self, engine, shaft, gain, weight, ocv, d0, d1, d2):
        """The battery part of d(cost)/d(T_ice), weight g dI/dP dP/dT_em (decreasing in
        T_ice); inf beyond the cells' power (more engine torque helps there)."""
        motor = shaft - gain * engine
        power = (d0 * motor + d1) * motor + d2 + self.aux
        disc = ocv * ocv - 4.0 * self.resistance * power / self.cells
        if disc <= 0.0:
            return math.inf
        di_dp = 1.0 / (self.cells * math.sqrt(disc))          # = 1 / (n (V - 2 R I))
        return weight * gain * di_dp * (2.0 * d0 * motor + d1)

    def _minimise(self, shaft, gain, engine_speed, weight, low, high, ocv, d0, d1, d2, tolerance=0.01):
        """Zero crossing of the increasing derivative on [low, high] (or the end where it
        has none). The fuel slope is constant between the envelope's kinks, so first the
        piece where the derivative changes sign is found (at most one evaluation per kink);
        the crossing is then that piece's end kink (the fuel slope jumps over zero) or the
        root of a smooth function inside it, by the Illinois variant of regula falsi to
        ``tolerance`` N m."""
        args = (shaft, gain, weight, ocv, d0, d1, d2)
        scale = self.fuel_price * self.step_s
        fuel_slope = lambda engine: scale * self.scalar.fuel_rate_and_slope(engine_speed, engine)[1]
        derivative = lambda engine, slope: slope - self._battery_term(engine, *args)
        if derivative(low, fuel_slope(low)) >= 0.0:
            return low
        if derivative(high, fuel_slope(high)) <= 0.0:
            return high
        points = [low] + sorted(k for k in self.scalar.fuel_kinks(engine_speed) if low < k < high) + [high]
        j = 0
        while j < len(points) - 2 and derivative(points[j + 1], fuel_slope(points[j + 1])) < 0.0:
            j += 1
        a, b = points[j], points[j + 1]
        slope = fuel_slope(a)                       # the fuel slope on [a, b)
        if derivative(b, slope) <= 0.0:
            return b                                # the crossing is the kink at b
        return self._root(lambda engine: derivative(engine, slope), a, b, tolerance)

    @staticmethod
    def _root(f, a, b, tolerance):
        """Root of an increasing f with f(a) < 0 < f(b) (f may be -inf near a): Illinois."""
        fa, fb, side = f(a), f(b), 0
        if not math.isfinite(fa):
            fa = -abs(fb) * 1e3
        for _ in range(60):
            c = (a * fb - b * fa) / (fb - fa)
            fc = f(c)
            if not math.isfinite(fc):
                fc = -abs(fb) * 1e3
            if fc > 0.0:
                b, fb = c, fc
                if side == -1:
                    fa *= 0.5
                side = -1
            else:
                a, fa = c, fc
                if side == 1:
                    fb *= 0.5
                side = 1
            if b - a < tolerance:
                break
        return 0.5 * (a + b)

    def engine_only(self, demand, motor_speed, gear):
        """A safe answer when the state cannot be trusted: the engine alone meeting the
        demand within its full load in ``gear`` (an unknown gear counts as first), motor off."""
        gear = gear if 1 <= gear <= len(self.gear_ratios) else 1
        ratio = self.gear_ratios[gear - 1]
        gain = ratio * self.gear_efficiencies[gear - 1] * self.final_drive_ratio * self.final_drive_efficiency
        limit = self.scalar.engine_max_torque(max(motor_speed * ratio, self.idle_speed))
        return True, min(max(demand / gain, 0.0), limit), 0.0

    def step(self, time_s, demand, motor_speed, gear, soc, lam):
        """The command for one step: (engine_on, engine torque, motor torque)."""
        off = self.best_split(demand, motor_speed, gear, soc, lam, False)
        on = self.best_split(demand, motor_speed, gear, soc, lam, True)
        runnable = math.isfinite(on.cost)           # the engine can run in the reported gear
        if not runnable:
            self.engine_on = False
        elif not off.feasible:
            self.engine_on = True                   # the motor alone cannot meet the demand
        elif time_s >= self.next_decision:
            steps = self.decision_period / self.step_s
            start = 0.0 if self.engine_on else self.start_penalty
            self.engine_on = on.feasible and on.cost * steps + start < off.cost * steps
            self.next_decision = time_s + self.decision_period
        chosen = on if self.engine_on else off
        return chosen.engine_on, chosen.engine_torque, chosen.motor_torque
