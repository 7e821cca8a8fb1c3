"""Equivalence-factor laws of Sec. 5.1 (Eqs. 20-23), in EUR per unit SoC (negative).

Sign convention: in Eq. 19 a discharge (x_i+1 < x_i) costs -lambda per unit SoC, so a
more negative lambda makes the battery dearer. The feedback therefore makes lambda
more negative when the SoC is below its target:

    lambda = lambda0 - Kp e - Ki integral(e dt),   e = x_target - x.

(The paper writes lambda0 + F_PI(e) with Kp = 250, Ki = 0.5, lambda0 = -36.3 in its own,
unstated units; with Eq. 19 as printed, positive gains there would push the SoC away from
the reference, so the paper's gains must carry the opposite sign convention. Ours are
tuned on the training trips, see config/ecms.yaml.)

- SoCReferenceLaw (Eqs. 20-21): target = the plan's SoC reference interpolated in
  distance (held beyond the plan's end); lambda0 from the plan's duals.
- CostToGoLaw (Eq. 22): lambda = dJ/dx at (z, x), from the plan's cost-to-go. The
  derivative is taken by central differences on the SoC grid and smoothed with a centred
  moving average over ``smoothing_points`` grid points (0.8 % SoC at M = 400) so that the
  piecewise-linear interpolation of J does not make lambda jump at every grid line; it
  is then interpolated bilinearly in (z, x) and clamped to [lambda_floor, 0].
- CostToGoPILaw: Eq. 22 with SoC feedback, lambda = dJ/dx(z, x) - Kp e - Ki integral(e dt)
  with e = x_DP(z) - x, x_DP the DP's own optimal SoC trajectory (the plan's reference).
  dJ/dx alone is nearly flat in x while x_f binds (the marginal value of charge is the
  same at every SoC), so the law has no pull back to the plan and the SoC can sag to
  soc_min mid-route; the PI on the DP trajectory adds that pull.
- CDCSLaw (Eq. 23): 0 above x_s = x_f + 0.025, else the PI on x_f.

The integrators have anti-windup: the integral is clamped to +-``integral_limit``
(in units of SoC x s).

``LAWS`` is the registry the node, the runner, the report and the launch file read: law
name -> class, each with its PowertrainCommand.STRATEGY_* id, the plan methods it follows
and ``from_plan``. Adding a law is one class with those four and one registry line (and
its STRATEGY_* constant in PowertrainCommand.msg; tests/test_registries.py holds them).
"""

import math
from dataclasses import dataclass

import numpy as np

from phev_core.components import Table1D, bilinear, locate


class PI:
    def __init__(self, kp, ki, integral_limit):
        self.kp, self.ki, self.limit = kp, ki, integral_limit
        self.integral = 0.0
        self.last_time = None

    def reset(self):
        self.integral, self.last_time = 0.0, None

    def __call__(self, time_s, error):
        if self.last_time is not None and time_s > self.last_time:
            integral = self.integral + error * (time_s - self.last_time)
            self.integral = min(max(integral, -self.limit), self.limit)
        self.last_time = time_s
        return self.kp * error + self.ki * self.integral


@dataclass(frozen=True)
class LawSettings:
    """What a law takes besides the plan: the PI gains and CDCS's values without a plan."""

    kp: float = 600.0
    ki: float = 0.3
    lambda0: float = -4.6          # EUR per unit SoC, CDCS's lambda0 when no plan gives one
    final_soc: float = 0.30        # CDCS's x_f when no plan gives one


class SoCReferenceLaw:
    name = 'soc_reference'
    strategy_id = 0                # PowertrainCommand.STRATEGY_SOC_REFERENCE
    plan_methods = ('detailed', 'simplified')

    @classmethod
    def from_plan(cls, plan, settings):
        return cls(plan, settings.kp, settings.ki)

    def __init__(self, plan, kp, ki, integral_limit=50.0):
        self.reference_at = Table1D(plan.route.boundaries_m, plan.soc_reference)   # held past the ends
        self.lambda0 = float(plan.lambda0)
        self.pi = PI(kp, ki, integral_limit)

    def __call__(self, time_s, position, soc):
        return min(self.lambda0 - self.pi(time_s, self.reference_at(position) - soc), 0.0)


class CDCSLaw:
    name = 'cdcs'
    strategy_id = 2                # PowertrainCommand.STRATEGY_CDCS
    plan_methods = ()              # needs no plan; takes x_f and lambda0 from any plan it gets

    @classmethod
    def from_plan(cls, plan, settings):
        lambda0 = plan.lambda0 if plan is not None and plan.lambda0 < 0 else settings.lambda0
        final_soc = plan.final_soc if plan is not None else settings.final_soc
        return cls(final_soc, lambda0, settings.kp, settings.ki)

    def __init__(self, final_soc, lambda0, kp, ki, integral_limit=50.0, margin=0.025):
        self.final_soc, self.switch_soc = final_soc, final_soc + margin
        self.lambda0 = lambda0
        self.pi = PI(kp, ki, integral_limit)

    def __call__(self, time_s, position, soc):
        if soc > self.switch_soc:
            self.pi.last_time = time_s          # no integration while depleting
            return 0.0
        return min(self.lambda0 - self.pi(time_s, self.final_soc - soc), 0.0)


class CostToGoLaw:
    name = 'cost_to_go'
    strategy_id = 1                # PowertrainCommand.STRATEGY_COST_TO_GO
    plan_methods = ('dp',)

    @classmethod
    def from_plan(cls, plan, settings):
        return cls(plan)

    def __init__(self, plan, smoothing_points=5, lambda_floor=-50.0):
        grid = np.asarray(plan.soc_grid, float)
        cost = np.asarray(plan.cost_to_go, float)
        slope = np.gradient(cost, grid, axis=1)
        if smoothing_points > 1:
            kernel = np.ones(smoothing_points) / smoothing_points
            pad = smoothing_points // 2
            padded = np.pad(slope, ((0, 0), (pad, pad)), mode='edge')
            slope = np.apply_along_axis(lambda row: np.convolve(row, kernel, mode='valid'), 1, padded)
        self.slope = np.clip(slope, lambda_floor, 0.0).tolist()
        self.positions = [float(z) for z in plan.route.boundaries_m]
        self.grid0, self.grid_step, self.points = float(grid[0]), float(grid[1] - grid[0]), len(grid)

    def __call__(self, time_s, position, soc):
        i, w = locate(self.positions, position)
        u = (soc - self.grid0) / self.grid_step
        j = min(max(int(math.floor(u)), 0), self.points - 2)
        b = min(max(u - j, 0.0), 1.0)
        return bilinear(self.slope, i, w, j, b)


class CostToGoPILaw(CostToGoLaw):
    name = 'cost_to_go_pi'
    strategy_id = 3                # PowertrainCommand.STRATEGY_COST_TO_GO_PI
    plan_methods = ('dp',)

    @classmethod
    def from_plan(cls, plan, settings):
        return cls(plan, settings.kp, settings.ki)

    def __init__(self, plan, kp, ki, integral_limit=50.0, **cost_to_go):
        super().__init__(plan, **cost_to_go)
        self.reference_at = Table1D(plan.route.boundaries_m, plan.soc_reference)   # the DP's trajectory
        self.pi = PI(kp, ki, integral_limit)

    def __call__(self, time_s, position, soc):
        return min(super().__call__(time_s, position, soc) - self.pi(time_s, self.reference_at(position) - soc), 0.0)


LAWS = {law.name: law for law in (SoCReferenceLaw, CostToGoLaw, CDCSLaw, CostToGoPILaw)}
FALLBACK_LAW = CDCSLaw          # what runs, flagged, while a law has no usable plan


def plan_refusal(law, plan):
    """Why ``law`` cannot follow ``plan`` (None if it can)."""
    if law.plan_methods and plan.method not in law.plan_methods:
        return f"plan method {plan.method!r} does not serve {law.name}"
    return None
