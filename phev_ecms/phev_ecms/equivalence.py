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

Every law built from a plan reads it at the car's route position: the GPS fix matched to
the plan's geometry (``ecms_core.route_position``; the odometer when the plan has none).

The integrators have anti-windup: the integral is clamped to +-``integral_limit``
(in units of SoC x s).

``LAWS`` is the registry the node, the runner, the report and the launch file read: law
name -> class, each with its PowertrainCommand.STRATEGY_* id, the plan methods it follows
and ``from_plan``. Adding a law is one class with those four and one registry line, its
STRATEGY_* constant in PowertrainCommand.msg (tests/test_registries.py holds them) and
its branch in ``ecms_core.law_value``.

The laws are evaluated by the compiled ``ecms_core.law_value``; each class below builds
its data (``law_data``) and keeps its integrator state (``law_state``), so the ECMS node,
the library loop and the plant's compiled loop run the same arithmetic.
"""

import math
from dataclasses import dataclass

import numpy as np

from phev_core.compiled import table1
from phev_ecms import ecms_core as core


NO_VEHICLE = np.full(core.E_SLOTS, -1.0)      # ECMS data with no vehicle tables


class CompiledLaw:
    """A law as (data, state) arrays for ``ecms_core.law_value``. Each law says what it
    prices charge from, ``lambda0`` (EUR per unit SoC at the route's start: a plan's, scaled
    by a calibration, or CDCS's own), and which SoC reference it pulls to,
    ``reference_source``: 'plan' (the plan's soc_reference), 'calibration' (the plan
    calibration's own) or '' (none); the run bags carry both (the report reads them)."""

    needs_calibration = False      # follows a plan's closed-loop calibration (refused without one)
    lambda0 = math.nan
    reference_source = ''

    def __call__(self, time_s, position, soc, latitude=math.nan, longitude=math.nan, motor_speed=0.0,
                 ecms_data=None):
        """lambda at odometer ``position``; with a GPS fix, at its route position; with the
        ECMS's data (ecms_core.ecms_data) and the motor's speed, the calibrated laws' energy
        state (ecms_core.energy_state_offset; without: the SoC alone)."""
        return core.law_value(self.law_state, self.law_data, NO_VEHICLE if ecms_data is None else ecms_data,
                              float(time_s), float(position), float(latitude), float(longitude), float(motor_speed),
                              float(soc))

    def _compile(self, route=None, **data):
        """The law's arrays; ``route`` (the plan's RouteModel) lends its geometry, so that
        the law reads the plan at the car's route position (ecms_core.route_position), and
        its speed and altitude profile to the engine decision's preview
        (ecms_core.preview_advantage, used when the ECMS has one)."""
        if route is not None and route.has_geometry:
            data['geometry'] = (route.boundaries_m, route.boundary_latitude, route.boundary_longitude)
        if route is not None:
            data['preview_route'] = (route.boundaries_m, route.boundary_speed, route.boundary_altitude)
        self.law_data = core.law_data(self.strategy_id, **data)
        self.law_state = np.zeros(core.LAW_STATE_SLOTS)

    def reset(self):
        """Back to a new trip's state: the compiled loop carries the law's state (route
        position, integral) along a trip, so a law driven on a second trip would start where
        the first ended."""
        self.law_state[:] = 0.0

    @property
    def locates_by_gps(self):
        """Whether the law matches the GPS fix to its plan's geometry (else: the odometer)."""
        return self.law_data[core.W_GEOMETRY] >= 0

    @property
    def route_position(self):
        """The route position of the last call (the odometer's without geometry or a match)."""
        return float(self.law_state[core.I_POSITION])

    @property
    def follows_reference(self):
        """Whether the law's PI follows a SoC reference (``reference_at``)."""
        return self.law_data[core.W_REFERENCE] >= 0

    def reference_at(self, position):
        """The SoC reference the law's PI follows, at a distance along the route."""
        offset = int(self.law_data[core.W_REFERENCE])
        if offset < 0:
            raise AttributeError(f"{self.name} follows no SoC reference")
        return table1(self.law_data, offset, float(position))

    @property
    def integral(self):
        """The PI's integral of the SoC error (SoC x s)."""
        return float(self.law_state[core.I_INTEGRAL])


# The Table 1 vehicle's charge-sustaining price of charge, EUR per unit SoC: the constant
# lambda with which this ECMS ends WLTC class 3b where it started, at x_f = 0.30
# (`cycle --cycle wltc_class3b --mode cs-lambda`: -5.425, within 0.0005 of x_f, as -5.413 is;
# tests/test_cycle.py holds it). CDCS sustains charge from it on every route, whatever plan.
CHARGE_SUSTAINING_LAMBDA = -5.41


@dataclass(frozen=True)
class LawSettings:
    """What a law takes besides the plan: the PI gains, CDCS's charge-sustaining price and
    its x_f without a plan."""

    kp: float = 600.0
    ki: float = 0.3
    lambda0: float = CHARGE_SUSTAINING_LAMBDA   # EUR per unit SoC, where CDCS's PI starts
    final_soc: float = 0.30        # CDCS's x_f when no plan gives one


class SoCReferenceLaw(CompiledLaw):
    name = 'soc_reference'
    strategy_id = 0                # PowertrainCommand.STRATEGY_SOC_REFERENCE
    plan_methods = ('detailed', 'simplified')

    @classmethod
    def from_plan(cls, plan, settings):
        return cls(plan, settings.kp, settings.ki)

    reference_source = 'plan'

    def __init__(self, plan, kp, ki, integral_limit=50.0):
        self.lambda0 = float(plan.lambda0)
        # the reference interpolated in distance, held past the ends
        self._compile(plan.route, kp=kp, ki=ki, integral_limit=integral_limit, lambda0=self.lambda0,
                      reference=(plan.route.boundaries_m, plan.soc_reference))


class CDCSLaw(CompiledLaw):
    name = 'cdcs'
    strategy_id = 2                # PowertrainCommand.STRATEGY_CDCS
    plan_methods = ()              # needs no plan; takes only x_f from any plan it gets

    @classmethod
    def from_plan(cls, plan, settings):
        """The baseline does not move with a plan: its price of charge is the vehicle's
        (``settings.lambda0``, CHARGE_SUSTAINING_LAMBDA by default), never a plan's lambda0
        (the paper's CDCS took the detailed plan's: -0.97 on a 6 km route, where one trip's
        CDCS burnt 25 % less than at -5.3, so the baseline moved with the plan); a plan gives
        it x_f."""
        final_soc = plan.final_soc if plan is not None else settings.final_soc
        return cls(final_soc, settings.lambda0, settings.kp, settings.ki)

    def __init__(self, final_soc, lambda0, kp, ki, integral_limit=50.0, margin=0.025):
        self.final_soc, self.switch_soc = final_soc, final_soc + margin
        self.lambda0 = lambda0
        self._compile(kp=kp, ki=ki, integral_limit=integral_limit, lambda0=lambda0, final_soc=final_soc,
                      switch_soc=self.switch_soc)


class CostToGoLaw(CompiledLaw):
    name = 'cost_to_go'
    strategy_id = 1                # PowertrainCommand.STRATEGY_COST_TO_GO
    plan_methods = ('dp', 'dp_expected')

    @classmethod
    def from_plan(cls, plan, settings):
        return cls(plan)

    def __init__(self, plan, smoothing_points=5, lambda_floor=-50.0, clip_before_smoothing=False):
        self.lambda0 = float(plan.lambda0)       # dJ/dx prices charge; the plan's price at its start
        grid = np.asarray(plan.soc_grid, float)
        cost = np.asarray(plan.cost_to_go, float)
        slope = np.gradient(cost, grid, axis=1)
        if clip_before_smoothing:
            slope = np.clip(slope, lambda_floor, 0.0)
        if smoothing_points > 1:
            kernel = np.ones(smoothing_points) / smoothing_points
            pad = smoothing_points // 2
            padded = np.pad(slope, ((0, 0), (pad, pad)), mode='edge')
            slope = np.apply_along_axis(lambda row: np.convolve(row, kernel, mode='valid'), 1, padded)
        self.slope = np.clip(slope, lambda_floor, 0.0)
        self._compile(plan.route, **self._data(plan))

    def _data(self, plan):
        grid = np.asarray(plan.soc_grid, float)
        return dict(slope=(plan.route.boundaries_m, float(grid[0]), float(grid[1] - grid[0]), self.slope))


class CostToGoPILaw(CostToGoLaw):
    name = 'cost_to_go_pi'
    strategy_id = 3                # PowertrainCommand.STRATEGY_COST_TO_GO_PI
    plan_methods = ('dp', 'dp_expected')
    reference_source = 'plan'

    @classmethod
    def from_plan(cls, plan, settings):
        return cls(plan, settings.kp, settings.ki)

    def __init__(self, plan, kp, ki, integral_limit=50.0, **cost_to_go):
        self.gains = dict(kp=kp, ki=ki, integral_limit=integral_limit)
        super().__init__(plan, **cost_to_go)

    def _data(self, plan):
        # the PI follows the DP's own optimal trajectory (the plan's reference)
        return dict(super()._data(plan), reference=(plan.route.boundaries_m, plan.soc_reference), **self.gains)


class SoCReferenceCalibratedLaw(CompiledLaw):
    """Eqs. 20-21 with the plan's closed-loop calibration (phev_comparison.calibration): lambda0
    times the calibrated price scale, and a proportional pull to the reference whose gain
    grows as the route's remaining distance shrinks (ecms_core.landing_gain): the plan's
    price decides early, the feedback lands the trip on x_f. No integral term. The pull
    compares energy states: SoC plus what the car's speed returns at its next stop,
    against the reference plus what the route model's speed there returns
    (ecms_core.energy_state_offset). The reference is the calibration's
    (PlanCalibration.reference: the plan's blended with the training trips' hindsight
    trajectory), else the plan's."""

    name = 'soc_reference_calibrated'
    strategy_id = 4                # PowertrainCommand.STRATEGY_SOC_REFERENCE_CALIBRATED
    plan_methods = ('detailed', 'simplified')
    needs_calibration = True

    @classmethod
    def from_plan(cls, plan, settings):
        return cls(plan, plan.calibration)

    def __init__(self, plan, calibration):
        self.lambda0 = float(calibration.price_scale * plan.lambda0)
        self.reference_source = 'calibration' if calibration.soc_reference else 'plan'
        self._compile(plan.route, kp=calibration.kp, lambda0=self.lambda0,
                      reference=(plan.route.boundaries_m, calibration.reference(plan)),
                      landing=(float(plan.route.boundaries_m[-1]), calibration.landing_min_m),
                      route_speed=(plan.route.boundaries_m, plan.route.boundary_speed))


class CostToGoCalibratedLaw(CostToGoLaw):
    """Eq. 22 with the plan's calibration: dJ/dx times the price scale, and the landing pull
    to the DP's own optimal trajectory (as SoCReferenceCalibratedLaw's; the calibration
    blends no hindsight trajectory into a DP plan's, phev_comparison.calibration says why). dJ/dx is clipped
    at PRICE_FLOOR_FACTOR x the plan's lambda0 (not -50): near the route's end, below the
    DP's reachable band, J rises as a steep ramp whose slope would make the ECMS charge the
    battery above x_f; the landing pull does that job instead. Chosen on training trips:
    the best calibrated fuel at x_f against CDCS went -6.60 -> -7.10 % (hilly_dc),
    -4.71 -> -4.95 % (expressway_ab), -5.36 -> -6.98 % (hilly_cd) with 1.5 instead of -50.

    The clip comes before the smoothing here: near the route's end the ramp's slope (about
    -50 below x_f against about -1 above) otherwise enters the moving average of the grid
    points just above x_f, so the law priced charge at the floor up to 2 grid points (0.35 %
    SoC) above x_f and charged the battery past x_f on the trips that run beyond the route
    model's end (hilly_dc trip_101 ended at 0.3097)."""

    PRICE_FLOOR_FACTOR = 1.5

    name = 'cost_to_go_calibrated'
    strategy_id = 5                # PowertrainCommand.STRATEGY_COST_TO_GO_CALIBRATED
    plan_methods = ('dp', 'dp_expected')
    needs_calibration = True

    @classmethod
    def from_plan(cls, plan, settings):
        return cls(plan, plan.calibration)

    def __init__(self, plan, calibration, **cost_to_go):
        self.calibration = calibration
        if plan.lambda0 < 0:
            cost_to_go.setdefault('lambda_floor', self.PRICE_FLOOR_FACTOR * float(plan.lambda0))
        cost_to_go.setdefault('clip_before_smoothing', True)
        super().__init__(plan, **cost_to_go)
        self.lambda0 = float(calibration.price_scale * plan.lambda0)
        self.reference_source = 'calibration' if calibration.soc_reference else 'plan'

    def _data(self, plan):
        c = self.calibration
        data = super()._data(plan)
        positions, grid0, step, slope = data['slope']
        return dict(slope=(positions, grid0, step, c.price_scale * slope), kp=c.kp,
                    reference=(plan.route.boundaries_m, c.reference(plan)),
                    landing=(float(plan.route.boundaries_m[-1]), c.landing_min_m),
                    route_speed=(plan.route.boundaries_m, plan.route.boundary_speed))


LAWS = {law.name: law for law in (SoCReferenceLaw, CostToGoLaw, CDCSLaw, CostToGoPILaw, SoCReferenceCalibratedLaw,
                                  CostToGoCalibratedLaw)}
FALLBACK_LAW = CDCSLaw          # what runs, flagged, while a law has no usable plan


def route_refusal(plan, trip_route):
    """Why ``plan`` cannot drive a trip of ``trip_route`` (None if it can, or if the trip's
    route is unknown, ''): a plan of another route."""
    if trip_route and plan.route_id != trip_route:
        return (f"plan for route {plan.route_id!r}, but the plant replays a trip of route {trip_route!r}: "
                f"a plan of another route")
    return None


def plan_refusal(law, plan):
    """Why ``law`` cannot follow ``plan`` (None if it can)."""
    if law.plan_methods and plan.method not in law.plan_methods:
        return f"plan method {plan.method!r} does not serve {law.name}"
    if law.needs_calibration and plan.calibration is None:
        return f"{law.name} needs a calibrated plan (phev_comparison.calibration); this {plan.method} plan has none"
    return None
