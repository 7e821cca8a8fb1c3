"""Scenario files: which trips of a route plan the strategy, which validate it, and the
SoC window (paper Sec. 5.2: training and validation sets, initial and final SoC).

A scenario is a YAML file beside the route's trip bags::

    route_id: hilly_cd
    description: ...
    synthetic: false
    training: [trip_021, trip_022, trip_023]
    validation: [trip_024, trip_059]
    initial_soc: 0.45
    final_soc: 0.30

Trip entries are bag directories relative to the scenario file.
"""

from dataclasses import dataclass
from pathlib import Path


from phev_core.errors import InputError, load_yaml_mapping

REQUIRED_KEYS = ('route_id', 'training', 'validation', 'initial_soc', 'final_soc')


@dataclass(frozen=True)
class Scenario:
    path: Path
    route_id: str
    training: tuple
    validation: tuple
    initial_soc: float
    final_soc: float
    description: str = ''
    synthetic: bool = False

    @property
    def trips(self):
        """Every trip of the scenario once, training first."""
        return tuple(dict.fromkeys(self.training + self.validation))


def load_scenario(path):
    """Load and check a scenario file; every error names the file, key and value."""
    path = Path(path)
    data = load_yaml_mapping(path, 'scenario keys')
    for key in REQUIRED_KEYS:
        if key not in data:
            raise InputError(path, key, None, "required key missing")

    def trip_list(key):
        entries = data[key]
        if not isinstance(entries, list) or not all(isinstance(entry, str) for entry in entries):
            raise InputError(path, key, entries, "expected a list of trip bag names")
        bags = []
        for entry in entries:
            bag = (path.parent / entry).resolve()
            if not (bag / 'metadata.yaml').is_file():
                raise InputError(path, key, entry, f"no trip bag at {bag}")
            bags.append(bag)
        return tuple(bags)

    training = trip_list('training')
    validation = trip_list('validation')
    if not training:
        raise InputError(path, 'training', data['training'], "at least one training trip is needed")
    if not validation:
        raise InputError(path, 'validation', data['validation'], "at least one validation trip is needed")
    both = [entry for entry, bag in zip(data['validation'], validation) if bag in set(training)]
    if both:
        # a plan tuned on a trip and judged on it flatters itself
        raise InputError(path, 'validation', both[0], "is listed under training too; a validation trip must not be "
                                                      "one the plans were fitted and calibrated on")

    socs = {}
    for key in ('initial_soc', 'final_soc'):
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < value < 1.0:
            raise InputError(path, key, value, "expected a state of charge strictly between 0 and 1")
        socs[key] = float(value)
    if socs['final_soc'] >= socs['initial_soc']:
        raise InputError(path, 'final_soc', socs['final_soc'],
                         f"must be below initial_soc ({socs['initial_soc']}) for a discharge strategy")
    route_id = data['route_id']
    if isinstance(route_id, int) and not isinstance(route_id, bool):
        route_id = str(route_id)                 # route_id: 42, unquoted, names route '42'
    if not isinstance(route_id, str) or not route_id.strip():
        raise InputError(path, 'route_id', route_id, "expected the route's name, a non-empty string")
    synthetic = data.get('synthetic', False)
    if not isinstance(synthetic, bool):      # a quoted 'false' would read as True
        raise InputError(path, 'synthetic', synthetic, "expected true or false (unquoted)")
    description = data.get('description', '')
    if not isinstance(description, str):
        raise InputError(path, 'description', description, "expected a text")
    return Scenario(path=path, route_id=route_id, training=training, validation=validation,
                    initial_soc=socs['initial_soc'], final_soc=socs['final_soc'],
                    description=description, synthetic=synthetic)


def check_soc_window(scenario, vehicle, vehicle_path=''):
    """The scenario's SoC window inside the vehicle's (soc_min, soc_max): an error that names
    the scenario's key and value and the vehicle's limit, instead of an infeasible plan
    later."""
    where = f" of the vehicle{f' {vehicle_path}' if vehicle_path else ''}"
    if scenario.initial_soc > vehicle.soc_max:
        raise InputError(scenario.path, 'initial_soc', scenario.initial_soc,
                         f"above battery.soc_max = {vehicle.soc_max}{where}")
    if scenario.final_soc < vehicle.soc_min:
        raise InputError(scenario.path, 'final_soc', scenario.final_soc,
                         f"below battery.soc_min = {vehicle.soc_min}{where}")
    return scenario


def find_scenarios(root):
    """Every scenario.yaml under ``root``, sorted."""
    return sorted(Path(root).glob('**/scenario.yaml'))


def route_of_trip_bag(path):
    """The route_id of the scenario.yaml in the trip bag's folder when that scenario lists
    the trip (bags/<route>/<trip>), else '' (a bag elsewhere: its route is unknown). A
    scenario that cannot be read counts as none."""
    path = Path(path)
    scenario_path = path.parent / 'scenario.yaml'
    if not scenario_path.is_file():
        return ''
    try:
        scenario = load_scenario(scenario_path)
    except InputError:
        return ''
    listed = {Path(trip).resolve() for trip in scenario.trips}
    return scenario.route_id if path.resolve() in listed else ''
