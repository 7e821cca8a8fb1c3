"""What a comparison set out to run (runs.yaml, written by commute before the runs): the
report lists the runs that never ran."""

from pathlib import Path

import yaml

from phev_core.errors import InputError

MANIFEST = 'runs.yaml'


def write_manifest(out_dir, route_id, specs, synthetic=False):
    """What the comparison set out to run (the report lists what never ran)."""
    entries = [{'name': spec.name, 'strategy': spec.strategy, 'trip': Path(spec.trip_bag).name} for spec in specs]
    (Path(out_dir) / MANIFEST).write_text(yaml.safe_dump({'route_id': route_id, 'synthetic': bool(synthetic),
                                                          'runs': entries}, sort_keys=False))


def read_manifest(out_dir):
    path = Path(out_dir) / MANIFEST
    if not path.is_file():
        return None
    try:
        data = yaml.safe_load(path.read_text())
        return data['route_id'], [entry['name'] for entry in data['runs']], bool(data.get('synthetic', False))
    except (yaml.YAMLError, KeyError, TypeError) as error:
        raise InputError(path, 'runs', str(path), f"not a run manifest ({type(error).__name__}: {error})") from None
