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
the ECMS prices a start as the car burns it; not a tuning knob). With a preview
(``PreviewSettings.horizon_s`` > 0, not in the paper), "off" also pays what ending the
period with the engine off costs the stages after it: a two-state DP over the route ahead
as the car predicts it from the plan's route model and its own speed, gear and position
(ecms_core.preview_advantage). The decision is held until the next one, except that the
engine is switched on at once when the motor alone cannot meet the demand (and off when
the engine cannot run in the reported gear).

The arithmetic is compiled (phev_ecms.ecms_core, numba); ``ECMS`` holds its data and
state arrays and keeps the plain-Python interface.
"""

from dataclasses import dataclass

import numpy as np

from phev_ecms import ecms_core as core


@dataclass(frozen=True)
class Split:
    engine_on: bool
    engine_torque: float
    motor_torque: float
    cost: float          # Eq. 19 without the start penalty, EUR for one step
    feasible: bool


def controller_settings(get):
    """(decision period s, PreviewSettings) of ecms_node's parameters (``get(name)`` their values)."""
    return get('decision_period_s'), core.PreviewSettings(
        horizon_s=get('preview_horizon_s'), settle_s=get('preview_settle_s'), persist_s=get('preview_persist_s'),
        upshift_speed=get('upshift_speed_radps'), downshift_speed=get('downshift_speed_radps'))


class ECMS:
    def __init__(self, model, step_s=0.01, decision_period_s=2.0, preview=core.PreviewSettings()):
        self.scalar = model.scalar()
        self.step_s = step_s
        self.decision_period = decision_period_s
        self.data = core.ecms_data(model, step_s, decision_period_s, preview)
        self.state = np.zeros(core.ECMS_STATE_SLOTS)
        self.start_penalty = float(self.data[core.E_START_PENALTY])
        v = model.vehicle
        self.gear_ratios, self.gear_efficiencies = list(v.gear_ratios), list(v.gear_efficiencies)
        self.final_drive_ratio, self.final_drive_efficiency = v.final_drive_ratio, v.final_drive_efficiency
        self.idle_speed = v.engine_idle_speed

    def reset(self):
        """Back to a new trip's state (engine off, no decision made yet)."""
        self.state[:] = 0.0

    @classmethod
    def from_parameters(cls, model, get):
        """The ECMS of ecms_node's parameters (``get(name)`` their values)."""
        period, preview = controller_settings(get)
        return cls(model, decision_period_s=period, preview=preview)

    @property
    def engine_on(self):
        return bool(self.state[core.E_ENGINE_ON])

    def best_split(self, demand, motor_speed, gear, soc, lam, engine_on):
        """Minimise Eq. 19 (without the start penalty) for a fixed engine state."""
        return Split(*core.best_split(self.data, float(demand), float(motor_speed), int(gear), float(soc),
                                      float(lam), bool(engine_on)))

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
        if not 1 <= gear <= len(self.gear_ratios):
            raise ValueError(f"gear {gear} outside 1..{len(self.gear_ratios)}")
        return core.ecms_step(self.state, self.data, float(time_s), float(demand), float(motor_speed), int(gear),
                              float(soc), float(lam))
