"""The comparison's strategies (the paper's Table 3 rows, Sec. 5): each row is an
equivalence-factor law (phev_ecms LAWS) following a plan of one planner method
(phev_core PLAN_METHODS), with its label in the report; the fleet evaluation draws its
strategies from the same table.

  soc_ref_detailed    SoC reference from the detailed convex model (Eqs. 20-21)
  soc_ref_simplified  SoC reference from the simplified convex model
  cost_to_go          dJ/dx from the DP cost-to-go (Eq. 22)
  cost_to_go_pi       dJ/dx plus a PI on the DP's own optimal SoC trajectory
  cdcs                charge depleting / charge sustaining (Eq. 23) from the vehicle's price of charge
and the laws of the plans calibrated on the training trips (``*_cal``; cost_to_go_expected_cal
follows the DP over the training trips' demands, on request only), and the calibrated
detailed plan driven by the ECMS with a preview of the route ahead (``soc_ref_detailed_preview``).

tests/test_registries.py holds the table against both registries.
"""

from dataclasses import dataclass


# The ECMS variants a strategy can drive with: ecms_node parameters over config/commute.yaml's.
# '' is the paper's (Sec. 5.1); 'preview' decides the engine every 1 s by a two-state DP
# over the next 30 s of the route as the car predicts it, its acceleration going on for 2 s
# (phev_ecms.ecms_core.preview_advantage; docs/tuning/tune_preview_persist_2026-12-25.txt).
CONTROLLERS = {
    '': (),
    'preview': (('decision_period_s', 1.0), ('preview_horizon_s', 30.0), ('preview_persist_s', 2.0)),
}


@dataclass(frozen=True)
class RunStrategy:
    """A row of the comparison: an equivalence-factor law (phev_ecms LAWS) following a plan
    of one planner method (phev_core PLAN_METHODS), with its label in the report, driven by
    the ECMS variant ``controller`` (CONTROLLERS)."""

    name: str
    law: str
    plan_method: str
    label: str
    controller: str = ''

    @property
    def ecms_parameters(self):
        """The ecms_node parameters this row sets."""
        return dict(CONTROLLERS[self.controller])

    @property
    def plan_key(self):
        """The plan this row follows: its method's, calibrated for its ECMS variant (a law's
        calibration holds for the controller it was calibrated with)."""
        return plan_key(self.plan_method, self.controller)


def plan_key(method, controller=''):
    """The name of a method's plan calibrated for an ECMS variant (its folder under plans/)."""
    return method if not controller else f"{method}_{controller}"


def parse_plan_keys(text, methods, option='--methods'):
    """[(plan key, method, controller)] of a comma-separated option value: planner methods
    (``methods``) or plan keys of a method and an ECMS variant (``detailed_preview``);
    InputError naming the unknown ones."""
    from phev_core.errors import InputError

    keys = {plan_key(method, controller): (method, controller) for method in methods for controller in CONTROLLERS}
    asked = [key.strip() for key in text.split(',') if key.strip()]
    unknown = [key for key in asked if key not in keys]
    if unknown or not asked:
        raise InputError(option, 'methods', text, f"unknown {unknown}; expected some of {sorted(keys)}")
    return [(key, *keys[key]) for key in asked]


# In the report's order.
RUN_STRATEGIES = {s.name: s for s in (
    RunStrategy('soc_ref_detailed', 'soc_reference', 'detailed', 'SoC-ref detailed'),
    RunStrategy('soc_ref_simplified', 'soc_reference', 'simplified', 'SoC-ref simplified'),
    # the disturbance experiment (Sec. 6): SoC reference re-planned through
    # /phev/planner/compute_plan from the state at the end of the traffic jam
    RunStrategy('soc_ref_replan', 'soc_reference', 'detailed', 'SoC-ref re-planned after the jam'),
    RunStrategy('cost_to_go', 'cost_to_go', 'dp', 'DP cost-to-go'),
    RunStrategy('cost_to_go_pi', 'cost_to_go_pi', 'dp', 'DP cost-to-go + PI on its trajectory'),
    # the plans calibrated in closed loop on the training trips (phev_comparison.calibration)
    RunStrategy('soc_ref_detailed_cal', 'soc_reference_calibrated', 'detailed', 'SoC-ref detailed, calibrated'),
    RunStrategy('soc_ref_simplified_cal', 'soc_reference_calibrated', 'simplified', 'SoC-ref simplified, calibrated'),
    RunStrategy('cost_to_go_cal', 'cost_to_go_calibrated', 'dp', 'DP cost-to-go, calibrated'),
    # the same law on the DP over the training trips' demands (Sec. 6; not in the default set)
    RunStrategy('cost_to_go_expected_cal', 'cost_to_go_calibrated', 'dp_expected',
                'DP expected cost-to-go, calibrated'),
    # the calibrated detailed plan with the engine decided over a preview of the route ahead
    RunStrategy('soc_ref_detailed_preview', 'soc_reference_calibrated', 'detailed',
                'SoC-ref detailed, calibrated, 30 s preview', 'preview'),
    RunStrategy('cdcs', 'cdcs', 'detailed', 'CDCS'),     # x_f of the detailed plan, the vehicle's price
)}
TABLE3_STRATEGIES = ('soc_ref_detailed', 'soc_ref_simplified', 'cost_to_go', 'cost_to_go_pi', 'soc_ref_detailed_cal',
                     'soc_ref_simplified_cal', 'cost_to_go_cal', 'soc_ref_detailed_preview', 'cdcs')
DISTURBANCE_STRATEGIES = ('soc_ref_detailed', 'soc_ref_replan', 'cost_to_go')
