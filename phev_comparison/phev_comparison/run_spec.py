"""What one run of the comparison is (RunSpec), the node parameters both engines share
(the nodes' defaults, config/commute.yaml, an ECMS variant's) and the custom data every run
bag carries (what the report reads back).
"""

import os
from dataclasses import dataclass
from pathlib import Path

from phev_comparison.strategies import RUN_STRATEGIES


def shared_parameters():
    """Node parameters from config/commute.yaml (shared with the launch file)."""
    import yaml
    from ament_index_python.packages import get_package_share_directory

    path = Path(get_package_share_directory('phev_comparison')) / 'config' / 'commute.yaml'
    data = yaml.safe_load(path.read_text())
    return {node: values.get('ros__parameters', {}) for node, values in data.items()}


def node_defaults(parameters):
    """name -> default of a node's PARAMETERS table (the one place the defaults live)."""
    return {name: default for name, default, *_ in parameters}


def ecms_variant_settings(controller=''):
    """(decision period s, PreviewSettings) of the ECMS variant ``controller``
    (strategies.CONTROLLERS): the ECMS node's defaults, then config/commute.yaml's ECMS
    parameters, then the variant's; what the engines drive a strategy of that variant with
    and its plan is calibrated for."""
    from phev_comparison.strategies import CONTROLLERS
    from phev_ecms.ecms import controller_settings
    from phev_ecms.node_parameters import PARAMETERS

    values = {**node_defaults(PARAMETERS), **shared_parameters().get('ecms', {}), **dict(CONTROLLERS[controller])}
    return controller_settings(values.get)


@dataclass(frozen=True)
class RunSpec:
    name: str
    strategy: str
    trip_bag: str
    plan_bag: str
    out_dir: str
    initial_soc: float
    max_duration_s: float = 0.0
    kp: float = None          # None: from config/commute.yaml
    ki: float = None
    domain_id: int = None     # ROS domain of the run (set by run_all: runs must not hear each other)
    disturbance: tuple = None  # (position m, duration s, extra aux W): a traffic jam
    final_soc: float = 0.30
    vehicle: str = ''         # vehicle YAML ('' = phev_core's Table 1 vehicle)


# The custom-data keys of what a run's law says it priced charge from (EUR per unit SoC) and
# which SoC reference it pulled to (phev_ecms.equivalence.CompiledLaw): the report reads them.
LAW_LAMBDA0_KEY, LAW_REFERENCE_KEY = 'phev.law_lambda0', 'phev.law_reference'


def ecms_values(spec, shared=None):
    """The ecms_node parameters of a run: the node's defaults, config/commute.yaml's
    (``shared``: shared_parameters()), the strategy's ECMS variant's, then the run's own gains."""
    from phev_ecms.node_parameters import PARAMETERS

    strategy = RUN_STRATEGIES[spec.strategy]
    shared = shared_parameters() if shared is None else shared
    values = {**node_defaults(PARAMETERS), **shared.get('ecms', {}), **strategy.ecms_parameters}
    if spec.kp is not None:
        values['kp'] = spec.kp
    if spec.ki is not None:
        values['ki'] = spec.ki
    return values


def law_settings(values):
    """The LawSettings of ecms_node parameters ``values``, as the node makes them."""
    from phev_ecms.equivalence import LawSettings

    return LawSettings(kp=values['kp'], ki=values['ki'], lambda0=values['cdcs_lambda0'], final_soc=values['final_soc'])


def run_law(spec, plan, settings):
    """The law a run drives on ``plan``, built as the ECMS node builds it from its parameters
    (``settings``: law_settings(ecms_values(spec)))."""
    from phev_ecms.equivalence import LAWS

    return LAWS[RUN_STRATEGIES[spec.strategy].law].from_plan(plan, settings)


def run_custom_data(spec, law):
    """The custom data of a run bag (what the report reads back: run, strategy, inputs, and
    what the run's ``law`` priced charge from and pulled to; None: no law of the strategy ran)."""
    relative = lambda path: os.path.relpath(path, spec.out_dir) if path else ''
    custom = {'phev.run': spec.name, 'phev.strategy': spec.strategy, 'phev.trip_bag': relative(spec.trip_bag),
              'phev.plan_bag': relative(spec.plan_bag), 'phev.initial_soc': str(spec.initial_soc),
              'phev.vehicle': relative(spec.vehicle)}
    if law is not None:
        custom.update({LAW_LAMBDA0_KEY: f'{float(law.lambda0):.6g}', LAW_REFERENCE_KEY: law.reference_source})
    return custom


def jam_custom_data(jam):
    """The custom data of a run bag with a traffic jam (start s, end s, position m)."""
    return {'phev.jam_start_s': f'{jam[0]:.3f}', 'phev.jam_end_s': f'{jam[1]:.3f}',
            'phev.jam_position_m': f'{jam[2]:.1f}'}
