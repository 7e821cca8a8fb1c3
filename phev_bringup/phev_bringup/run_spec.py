"""What one run of the comparison is (RunSpec), the node parameters both engines share
(the nodes' defaults, config/commute.yaml, an ECMS variant's) and the custom data every run
bag carries (what the report reads back).
"""

import os
from dataclasses import dataclass
from pathlib import Path

from phev_bringup.strategies import RUN_STRATEGIES


def shared_parameters():
    """Node parameters from config/commute.yaml (shared with the launch file)."""
    import yaml
    from ament_index_python.packages import get_package_share_directory

    path = Path(get_package_share_directory('phev_bringup')) / 'config' / 'commute.yaml'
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
    from phev_bringup.strategies import CONTROLLERS
    from phev_ecms.ecms import controller_settings
    from phev_ecms.ecms_node import PARAMETERS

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


# The custom-data key of a CDCS run's charge-sustaining price (EUR per unit SoC, the ECMS's
# cdcs_lambda0): the report's price-of-charge table reads it.
CDCS_LAMBDA0_KEY = 'phev.cdcs_lambda0'


def run_custom_data(spec, cdcs_lambda0=None):
    """The custom data of a run bag (what the report reads back: run, strategy, inputs; a CDCS
    run's ``cdcs_lambda0`` too)."""
    relative = lambda path: os.path.relpath(path, spec.out_dir) if path else ''
    custom = {'phev.run': spec.name, 'phev.strategy': spec.strategy, 'phev.trip_bag': relative(spec.trip_bag),
              'phev.plan_bag': relative(spec.plan_bag), 'phev.initial_soc': str(spec.initial_soc),
              'phev.vehicle': relative(spec.vehicle)}
    strategy = RUN_STRATEGIES.get(spec.strategy)
    if strategy is not None and strategy.law == 'cdcs' and cdcs_lambda0 is not None:
        custom[CDCS_LAMBDA0_KEY] = f'{float(cdcs_lambda0):.6g}'
    return custom


def jam_custom_data(jam):
    """The custom data of a run bag with a traffic jam (start s, end s, position m)."""
    return {'phev.jam_start_s': f'{jam[0]:.3f}', 'phev.jam_end_s': f'{jam[1]:.3f}',
            'phev.jam_position_m': f'{jam[2]:.1f}'}
