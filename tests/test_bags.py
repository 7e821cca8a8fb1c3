"""The shipped trip bags and scenario files: readable, complete, with provenance."""

import csv

import numpy as np
import pytest
import yaml

from conftest import BAGS, DATA, write_csv
from phev_core.errors import InputError
from phev_core.scenario import find_scenarios, load_scenario
from phev_core.trip_bag import bag_custom_data, read_trip_bag
from phev_core.trip_csv import read_trip_csv

ROUTES = {'expressway_ab': ['026', '027', '028', '029', '064'], 'expressway_ba': ['030', '065'],
          'hilly_cd': ['021', '022', '023', '024', '059'], 'hilly_dc': ['025', '099', '100', '101']}


def test_every_real_trip_is_a_bag_in_its_route_folder():
    for route, numbers in ROUTES.items():
        assert sorted(p.name for p in (BAGS / route).iterdir() if p.is_dir()) == [f'trip_{n}' for n in numbers]
    assert sorted(p.name for p in BAGS.iterdir() if p.is_dir()) == sorted(list(ROUTES) + ['gothenburg_commute'])
    assert sorted(p.stem for p in DATA.glob('trip_*.csv')) == sorted(
        f'trip_{n}' for numbers in ROUTES.values() for n in numbers)


@pytest.mark.parametrize('route, number', [(r, n) for r, ns in ROUTES.items() for n in ns])
def test_bag_holds_the_csv_samples_and_provenance(route, number):
    bag = BAGS / route / f'trip_{number}'
    trip = read_trip_bag(bag)
    rows = list(csv.DictReader((DATA / f'trip_{number}.csv').read_text().splitlines()[1:]))
    assert len(trip.time_s) == len(rows)
    np.testing.assert_allclose(trip.speed_mps * 3.6, [float(r['speed_kmh']) for r in rows], atol=1e-9)
    np.testing.assert_allclose(trip.altitude_m, [float(r['altitude_m']) for r in rows])
    custom = bag_custom_data(bag)
    assert f'MOTIVES-LAB real-world trip {number}' in custom['source'] and 'MIT' in custom['source']
    assert custom['synthetic'] == 'false'
    metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count'] for t in metadata['topics_with_message_count']}
    assert counts == {'/vehicle/twist': len(rows), '/gps/fix': len(rows)}
    assert metadata['storage_identifier'] == 'mcap'


def test_scenarios_are_valid_and_keep_to_their_route():
    scenarios = [s for s in (load_scenario(path) for path in find_scenarios(BAGS)) if not s.synthetic]
    assert sorted(s.route_id for s in scenarios) == sorted(ROUTES)
    for scenario in scenarios:
        assert not set(scenario.training) & set(scenario.validation)
        assert scenario.final_soc == 0.30
        assert {bag.parent.name for bag in scenario.trips} == {scenario.route_id}


def scenario_text(**changes):
    data = {'route_id': 'r', 'training': ['a'], 'validation': ['b'], 'initial_soc': 0.5, 'final_soc': 0.3}
    data.update(changes)
    return yaml.safe_dump({k: v for k, v in data.items() if v is not None})


@pytest.mark.parametrize('changes, key, value, words', [
    ({'training': None}, 'training', None, 'required key missing'),
    ({'training': ['missing_trip']}, 'training', 'missing_trip', 'no trip bag at'),
    ({'training': []}, 'training', [], 'at least one training trip'),
    ({'initial_soc': 1.5}, 'initial_soc', 1.5, 'strictly between 0 and 1'),
    ({'final_soc': 'low'}, 'final_soc', 'low', 'strictly between 0 and 1'),
    ({'final_soc': 0.6}, 'final_soc', 0.6, 'must be below initial_soc'),
    ({'validation': 'a'}, 'validation', 'a', 'expected a list'),
    ({'validation': ['b', 'a']}, 'validation', 'a', 'is listed under training too'),
])
def test_bad_scenario_names_file_key_and_value(tmp_path, changes, key, value, words):
    trip = read_trip_csv(write_csv(tmp_path / 'a.csv', [[0, 1, 43, 125, 200], [1, 2, 43, 125, 200]]))
    from phev_core.trip_bag import write_trip_bag
    write_trip_bag(trip, tmp_path / 'a')
    write_trip_bag(trip, tmp_path / 'b')
    path = tmp_path / 'scenario.yaml'
    path.write_text(scenario_text(**changes))
    with pytest.raises(InputError) as caught:
        load_scenario(path)
    assert (caught.value.source, caught.value.field, caught.value.value) == (str(path), key, value)
    assert words in str(caught.value)


def test_shipped_bags_are_exactly_what_the_import_script_makes(tmp_path):
    import subprocess

    from conftest import ROOT

    # one trip with a logged start time, one without (stamps from 0)
    result = subprocess.run(['bash', str(ROOT / 'bags' / 'import_motives.sh'), '--out', str(tmp_path), '021', '026'],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    for route, trip in (('hilly_cd', 'trip_021'), ('expressway_ab', 'trip_026')):
        for name in (f'{trip}_0.mcap', 'metadata.yaml'):
            assert (tmp_path / route / trip / name).read_bytes() == (BAGS / route / trip / name).read_bytes()
    assert read_trip_bag(BAGS / 'expressway_ab' / 'trip_026').start_time_ns is None
    assert read_trip_bag(BAGS / 'hilly_cd' / 'trip_021').start_time_ns == 1683699262340281000
