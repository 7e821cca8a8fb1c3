"""The cache of plans, calibrations, bounds and oracles (phev_core.cache): a result is
reused only where every input is the same (a trip's bytes, the vehicle, x0, x_f, the
settings, the code), a damaged entry is recomputed with one warning and never used, and
two writers at once leave one whole entry."""

import json
import multiprocessing
import shutil

import pytest
import yaml

from conftest import BAGS
from phev_core import cache as cache_module
from phev_core.cache import Cache, fingerprint, files_fingerprint
from phev_core.trip_bag import bag_custom_data, read_trip_bag, write_trip_bag


def test_fingerprint_tells_types_and_values_apart():
    import numpy as np

    assert len({fingerprint(v) for v in (1, 1.0, '1', True, None, [1], (1.0,), {'1': 1})}) == 8
    assert fingerprint({'a': 1, 'b': 2.5}) == fingerprint({'b': 2.5, 'a': 1})
    assert fingerprint(0.1 + 0.2) != fingerprint(0.3)          # exact bits, not a rounded print
    assert fingerprint(np.arange(3.0)) != fingerprint(np.arange(3))
    assert fingerprint(np.zeros((2, 3))) != fingerprint(np.zeros((3, 2)))
    with pytest.raises(TypeError, match='cannot describe a object'):
        fingerprint(object())


def test_files_fingerprint_follows_every_byte_and_skips(tmp_path):
    (tmp_path / 'pkg' / 'cli').mkdir(parents=True)
    module = tmp_path / 'pkg' / 'law.py'
    module.write_text('GAIN = 10.0\n')
    (tmp_path / 'pkg' / 'cli' / 'main.py').write_text('x = 1\n')
    before = files_fingerprint(tmp_path / 'pkg', skip=('cli',))
    module.write_text('GAIN = 10.5\n')
    changed = files_fingerprint(tmp_path / 'pkg', skip=('cli',))
    (tmp_path / 'pkg' / 'cli' / 'main.py').write_text('x = 2\n')
    assert before != changed
    assert files_fingerprint(tmp_path / 'pkg', skip=('cli',)) == changed       # a skipped file does not count
    (tmp_path / 'pkg' / 'law.py').rename(tmp_path / 'pkg' / 'law2.py')
    assert files_fingerprint(tmp_path / 'pkg', skip=('cli',)) != changed       # nor does a file's name go unseen


def test_code_fingerprint_covers_the_laws_and_dp():
    from pathlib import Path

    import phev_ecms.ecms_core
    import phev_planner.hindsight

    for module in (phev_ecms.ecms_core, phev_planner.hindsight):
        folder = Path(module.__file__).resolve().parent
        assert folder.name in cache_module.COMPUTING_PACKAGES
    assert len(cache_module.code_fingerprint()) == 64


def entry_files(tmp_path, text='0.25 kg'):
    (tmp_path / 'result').mkdir(exist_ok=True)
    (tmp_path / 'result' / 'fuel.txt').write_text(text)
    (tmp_path / 'scores.csv').write_text('scale,score\n1.0,2.0\n')
    return {'result': tmp_path / 'result', 'scores.csv': tmp_path / 'scores.csv'}


def test_an_entry_round_trips_and_a_damaged_one_is_recomputed(tmp_path):
    warnings = []
    cache = Cache(tmp_path / 'cache', log=warnings.append)
    key = cache.key('plan', {'x0': 0.4})
    assert cache.lookup('plan', key) is None
    folder = cache.store('plan', key, entry_files(tmp_path), log_lines=['plan detailed: 0.47 EUR'])
    found, entry = cache.lookup('plan', key)
    assert found == folder and entry['log'] == ['plan detailed: 0.47 EUR']
    Cache.restore(found, {'result': 'plans/result', 'scores.csv': 'plans/scores.csv'}, tmp_path / 'out')
    assert (tmp_path / 'out' / 'plans' / 'result' / 'fuel.txt').read_text() == '0.25 kg'
    assert cache.summary().startswith(f"cache {tmp_path / 'cache'}: reused plan 1 of 2")

    (folder / 'result' / 'fuel.txt').write_text('0.26 kg')            # one byte changed
    assert cache.lookup('plan', key) is None
    assert len(warnings) == 1 and 'damaged' in warnings[0] and 'fuel.txt does not match its hash' in warnings[0]
    assert not folder.exists()                                      # dropped, to be stored afresh

    folder = cache.store('plan', key, entry_files(tmp_path))
    (folder / 'entry.json').write_text('{"kind": "pl')              # a cut entry file
    assert cache.lookup('plan', key) is None and len(warnings) == 2 and 'JSONDecodeError' in warnings[1]
    folder = cache.store('plan', key, entry_files(tmp_path))
    (folder / 'scores.csv').unlink()
    assert cache.lookup('plan', key) is None and len(warnings) == 3


def test_no_cache_stores_nothing(tmp_path):
    cache = Cache(None)
    assert cache.store('plan', 'k', entry_files(tmp_path)) is None and cache.lookup('plan', 'k') is None
    assert cache.summary() == ''


def _store_many(root, source, rounds):
    cache = Cache(root)
    for _ in range(rounds):
        cache.store('bound', 'same-key', {'result': source / 'result', 'scores.csv': source / 'scores.csv'})
        hit = cache.lookup('bound', 'same-key')
        assert hit is not None, 'a reader saw a half-written entry'


def test_two_writers_at_once_leave_one_whole_entry(tmp_path):
    entry_files(tmp_path)
    context = multiprocessing.get_context('spawn')
    writers = [context.Process(target=_store_many, args=(tmp_path / 'cache', tmp_path, 30)) for _ in range(2)]
    for writer in writers:
        writer.start()
    for writer in writers:
        writer.join(120)
    assert [w.exitcode for w in writers] == [0, 0]
    assert sorted(p.name for p in (tmp_path / 'cache' / 'bound').iterdir()) == ['same-key']   # no leftovers
    assert Cache(tmp_path / 'cache').lookup('bound', 'same-key') is not None


@pytest.fixture
def route(tmp_path):
    """A copy of hilly_cd: two training trips and one validation trip, and its scenario."""
    for trip in ('trip_021', 'trip_022', 'trip_024'):
        shutil.copytree(BAGS / 'hilly_cd' / trip, tmp_path / 'bags' / trip)
    scenario = {'route_id': 'hilly_cd', 'training': ['trip_021', 'trip_022'], 'validation': ['trip_024'],
                'initial_soc': 0.40, 'final_soc': 0.30}
    path = tmp_path / 'bags' / 'scenario.yaml'
    path.write_text(yaml.safe_dump(scenario))
    return path


def plan_log(route, out, cache, vehicle=''):
    from phev_comparison.planning import plan_scenario

    lines = []
    plan_scenario(route, out, log=lines.append, vehicle=vehicle, calibrate=False, methods={'simplified'}, cache=cache)
    return [line for line in lines if line.startswith('plan simplified')]


def test_a_plan_is_reused_only_when_every_input_is_the_same(route, tmp_path, monkeypatch):
    from phev_core.vehicle import default_vehicle_path

    cache = Cache(tmp_path / 'cache')
    out = tmp_path / 'out'
    first = plan_log(route, out, cache)
    assert len(first) == 1 and not first[0].endswith('[cached]')
    again = plan_log(route, tmp_path / 'out2', cache)
    assert again == [f"{first[0]} [cached]"]
    assert files_fingerprint(tmp_path / 'out2' / 'plans' / 'simplified') == \
        files_fingerprint(out / 'plans' / 'simplified')              # the same bag, byte for byte

    outs = iter(range(100))

    def recomputed(**kwargs):
        return not plan_log(route, tmp_path / f'out_{next(outs)}', cache, **kwargs)[0].endswith('[cached]')

    # x0 of the scenario
    data = yaml.safe_load(route.read_text())
    route.write_text(yaml.safe_dump({**data, 'initial_soc': 0.41}))
    assert recomputed()
    route.write_text(yaml.safe_dump(data))
    assert not recomputed()
    # one training trip's bytes (its metadata, the samples as they were)
    trip = route.parent / 'trip_022'
    write_trip_bag(read_trip_bag(trip), trip, custom_data={**bag_custom_data(trip), 'phev.note': 'copied'},
                   force=True)
    assert recomputed()
    # a vehicle field
    vehicle = yaml.safe_load(default_vehicle_path().read_text())
    vehicle['chassis']['mass'] = '1730 kg'
    (tmp_path / 'vehicle.yaml').write_text(yaml.safe_dump(vehicle))
    assert recomputed(vehicle=str(tmp_path / 'vehicle.yaml'))
    # the code that computes it
    monkeypatch.setitem(cache_module._CODE, 'code', 'a changed planner')
    assert recomputed()
    assert cache.hits['plan'] == 2


def test_the_yardsticks_of_a_trip_are_reused_only_when_every_input_is_the_same(route, tmp_path):
    from phev_comparison.yardsticks import Yardsticks
    from phev_core.scenario import load_scenario

    scenario = load_scenario(route)
    trip = scenario.validation[0]
    cache = Cache(tmp_path / 'cache')

    def yardsticks(out, **kwargs):
        lines = []
        settings = {'max_duration_s': 120.0, **kwargs}
        run = Yardsticks(settings.pop('scenario', scenario), [trip], out, lines.append, jobs=1, cache=cache,
                         **settings)
        run.wait()
        return lines

    first = yardsticks(tmp_path / 'a')
    assert not any(line.endswith('[cached]') for line in first)
    again = yardsticks(tmp_path / 'b')
    assert sum(line.endswith('[cached]') for line in again) == 3    # oracle, bound, replay
    for relative in ('oracle/trip_024.json', 'bounds/trip_024.json', 'bound_replay/trip_024.json'):
        assert json.loads((tmp_path / 'b' / relative).read_text()) == \
            json.loads((tmp_path / 'a' / relative).read_text())
    assert files_fingerprint(tmp_path / 'b' / 'bounds' / 'trip_024') == files_fingerprint(tmp_path / 'a' / 'bounds' /
                                                                                         'trip_024')
    from dataclasses import replace

    assert not any(line.endswith('[cached]') for line in yardsticks(tmp_path / 'c', max_duration_s=100.0))
    assert not any(line.endswith('[cached]') for line in yardsticks(tmp_path / 'd', scenario=replace(scenario,
                                                                                                       final_soc=0.31)))
    assert cache.hits['yardsticks'] == 1
