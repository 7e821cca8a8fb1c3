"""Careless and hostile files and folders: --force replaces only what the project wrote
and only after every input was read; implausible logs are refused naming what was found;
hostile YAML costs nothing; the report never mixes routes and lists what never ran."""

import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from ament_index_python.packages import get_package_prefix

from conftest import BAGS, real_rows, write_csv
from phev_comparison.cli.commute import run_trip_names
from phev_comparison.report import report, write_manifest
from phev_comparison.strategies import TABLE3_STRATEGIES
from phev_comparison.run_spec import RunSpec
from phev_core.bag_types import qos, typestore
from phev_core.bag_writer import BagWriter
from phev_core.errors import InputError
from phev_core.plan import Plan
from phev_core.route_model import RouteModel
from phev_core.scenario import load_scenario
from phev_core.topics import PLAN, STATE
from phev_core.trip import Trip
from phev_core.trip_bag import read_trip_bag, write_trip_bag
from phev_core.trip_csv import read_trip_csv


def executable(package, name):
    return str(Path(get_package_prefix(package)) / 'lib' / package / name)


def segment_rows(count=300):
    rows = real_rows(count=count)
    t0 = float(rows[0][0])
    return [[f"{float(row[0]) - t0:g}"] + row[1:] for row in rows]


def folder_listing(path):
    return sorted(str(p.relative_to(path)) for p in path.rglob('*'))


def test_commute_force_with_a_typo_in_the_scenario_deletes_nothing(tmp_path):
    out = tmp_path / 'out'
    (out / 'plans').mkdir(parents=True)
    (out / 'plans' / 'keep.txt').write_text('results of yesterday')
    (out / '.phev_output').write_text('written by phev_bringup commute\n')
    before = folder_listing(out)
    result = subprocess.run([executable('phev_bringup', 'commute'), '--scenario', str(tmp_path / 'scenaro.yaml'),
                             '--out', str(out), '--force'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    assert 'scenaro.yaml' in result.stderr
    assert folder_listing(out) == before


def test_commute_force_refuses_a_folder_it_did_not_write(tmp_path):
    out = tmp_path / 'thesis'
    out.mkdir()
    (out / 'chapter1.tex').write_text('months of work')
    result = subprocess.run([executable('phev_bringup', 'commute'), '--scenario',
                             str(BAGS / 'hilly_cd' / 'scenario.yaml'),
                             '--out', str(out), '--force'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    assert 'is not an output folder of phev_bringup commute' in result.stderr
    assert (out / 'chapter1.tex').read_text() == 'months of work'


def test_two_commutes_on_one_output_the_second_is_refused_and_nothing_is_lost(tmp_path):
    """Two `commute --force` on one --out at once: the output is locked before anything is
    moved, so the second is refused in one line and touches nothing; the first replaces
    the earlier output and completes."""
    out = tmp_path / 'out'
    out.mkdir()
    (out / '.phev_output').write_text('written by phev_bringup commute\n')
    (out / 'report.md').write_text('the earlier report')
    command = [executable('phev_bringup', 'commute'), '--scenario', str(BAGS / 'hilly_cd' / 'scenario.yaml'),
               '--out', str(out), '--force', '--trips', '1', '--max-duration', '30', '--strategies', 'cdcs',
               '--no-bound', '--no-cache']
    first = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lock = tmp_path / '.out.lock'
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (lock.is_file() and lock.read_text().strip()):
        time.sleep(0.02)
    assert lock.is_file(), 'the first commute never locked its output'
    second = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert second.returncode == 2 and 'Traceback' not in second.stderr
    assert f"is being written by another run (pid {first.pid}, phev_bringup commute)" in second.stderr, second.stderr
    assert len(second.stderr.strip().splitlines()) == 1
    stdout, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr[-3000:]
    assert '1 of 1 runs complete' in stdout
    assert 'the earlier report' not in (out / 'report.md').read_text()
    assert (out / 'runs' / 'trip_024_cdcs' / 'metadata.yaml').is_file()
    assert not lock.exists() and sorted(p.name for p in tmp_path.iterdir()) == ['out']   # nothing left beside it


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGKILL])
def test_a_stopped_commute_force_leaves_the_earlier_output_as_it_was(tmp_path, signum):
    """`commute --force` builds its output beside the earlier one, which stays where it is,
    untouched, until the new one is complete: stopped in the middle (Ctrl-C, or SIGKILL, which
    no clean-up sees), the earlier output is as it was. After Ctrl-C the stopped run's output
    is kept beside it, as out.interrupted, and commute says where each is."""
    out = tmp_path / 'out'
    (out / 'plans').mkdir(parents=True)
    (out / '.phev_output').write_text('written by phev_bringup commute\n')
    (out / 'report.md').write_text('the earlier report')
    (out / 'plans' / 'keep.txt').write_text('plans of yesterday')
    before = {path: path.read_bytes() for path in out.rglob('*') if path.is_file()}
    process = subprocess.Popen([executable('phev_bringup', 'commute'), '--scenario',
                                str(BAGS / 'hilly_cd' / 'scenario.yaml'), '--out', str(out), '--force', '--trips', '1',
                                '--strategies', 'cdcs,soc_ref_detailed', '--jobs', '1', '--no-bound', '--no-cache'],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    building = tmp_path / f'.out.building-{process.pid}'
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (building / 'plans').is_dir() and process.poll() is None:
        time.sleep(0.05)
    assert (building / 'plans').is_dir(), 'commute never built beside the earlier output'
    time.sleep(1.0)
    assert {path: path.read_bytes() for path in out.rglob('*') if path.is_file()} == before   # while it builds
    process.send_signal(signum)
    _, err = process.communicate(timeout=60)
    assert {path: path.read_bytes() for path in out.rglob('*') if path.is_file()} == before
    if signum == signal.SIGINT:
        assert process.returncode == 130 and 'Traceback' not in err, err[-3000:]
        kept = tmp_path / 'out.interrupted'
        assert (kept / '.phev_output').is_file() and (kept / 'plans').is_dir() and not building.exists()
        assert f"the bags in {kept / 'runs'} are closed" in err and f"{out} is as it was before this run" in err, err
    else:
        assert process.returncode == -signal.SIGKILL


def test_import_force_replaces_bags_only(tmp_path):
    csv = write_csv(tmp_path / 'trip.csv', segment_rows())
    folder = tmp_path / 'photos'
    folder.mkdir()
    (folder / 'holiday.jpg').write_bytes(b'\xff\xd8 jpeg')
    result = subprocess.run([executable('phev_core', 'import_trip'), str(csv), '-o', str(folder), '--force'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'is not a rosbag2 bag; --force replaces only bags' in result.stderr
    assert (folder / 'holiday.jpg').read_bytes() == b'\xff\xd8 jpeg'
    bag = tmp_path / 'bag'
    for _ in range(2):                                   # a bag is replaced with --force
        result = subprocess.run([executable('phev_core', 'import_trip'), str(csv), '-o', str(bag), '--force'],
                                capture_output=True, text=True, timeout=60)
        assert result.returncode == 0, result.stderr
    assert read_trip_bag(bag).length_m > 100


def implausible(tmp_path, kind):
    rows = segment_rows()
    if kind == 'gap':                                     # the logger lost an hour
        rows = rows[:150] + [[f"{float(r[0]) + 3600:g}"] + r[1:] for r in rows[150:]]
    elif kind == 'ms_as_s':                               # milliseconds in a seconds column
        rows = [[f"{float(r[0]) * 1000:g}"] + r[1:] for r in rows]
    elif kind == 'mps_as_kmh':                            # m/s written into the km/h column
        rows = [[r[0], f"{float(r[1]) / 3.6:.3f}"] + r[2:] for r in rows]
    elif kind == 'too_long':                              # a week-long "trip" (parked, 1 Hz)
        rows = [[str(t), '0', rows[0][2], rows[0][3], rows[0][4]] for t in range(0, 7 * 3600, 1)]
    return write_csv(tmp_path / f'{kind}.csv', rows)


@pytest.mark.parametrize('kind, field, words', [
    ('gap', 'sample interval', 'exceeds 5 s'),
    ('ms_as_s', 'sample interval', 'a wrong time unit'),
    ('mps_as_kmh', 'distance from speed', 'disagrees with the GPS path'),
    ('too_long', 'duration', 'exceeds 6 h'),
])
def test_implausible_logs_are_refused_naming_what_was_found(tmp_path, kind, field, words):
    path = implausible(tmp_path, kind)
    with pytest.raises(InputError) as error:
        read_trip_csv(path, start_time='none')
    assert error.value.field == field and words in str(error.value) and str(path) in str(error.value)
    result = subprocess.run([executable('phev_core', 'import_trip'), str(path), '-o', str(tmp_path / 'bag'),
                             '--start-time', 'none'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and field in result.stderr and 'Traceback' not in result.stderr
    assert not (tmp_path / 'bag').exists()
    if kind == 'gap':                                     # the user may insist
        result = subprocess.run([executable('phev_core', 'import_trip'), str(path), '-o', str(tmp_path / 'bag'),
                                 '--start-time', 'none', '--no-plausibility-check'], capture_output=True, text=True,
                                timeout=60)
        assert result.returncode == 0, result.stderr


def test_a_bag_with_a_time_jump_is_not_trained_on_or_driven(tmp_path):
    trip = read_trip_bag(BAGS / 'hilly_cd' / 'trip_021')
    jumped = Trip(trip.name, trip.time_s * 10.0, trip.speed_mps, trip.latitude_deg, trip.longitude_deg,
                  trip.altitude_m, trip.start_time_ns, trip.source)
    bag = write_trip_bag(jumped, tmp_path / 'jumped')
    with pytest.raises(InputError, match=r'jumped: sample interval = 10.0: s between samples'):
        read_trip_bag(bag)


@pytest.mark.parametrize('content, words', [
    (b'a: &x ["lol","lol","lol"]\nb: &y [*x,*x,*x,*x]\nc: [*y,*y,*y,*y]\n', 'aliases are not accepted'),
    (b'\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR', 'not UTF-8 text'),
    (b'route_id: x\n' + b'#' * (2 << 20), 'larger than'),
    (b'route_id: x\ninitial_soc: 0.5\nfinal_soc: 0.3\ninitial_soc: 0.9\n',
     r"key 'initial_soc' is given twice \(lines 2 and 4\)"),
    (b'route_id: ' + b'[' * 5000 + b']' * 5000 + b'\n', 'nested too deeply'),
    (b'route_id: x\ninitial_soc: ' + b'7' * 5000 + b'\n',
     'holds a value that cannot be read: .*value has 5000 digits$'),
])
def test_hostile_yaml_is_refused_at_once(tmp_path, content, words):
    path = tmp_path / 'scenario.yaml'
    path.write_bytes(content)
    start = time.monotonic()
    with pytest.raises(InputError, match=words):
        load_scenario(path)
    assert time.monotonic() - start < 2.0


def test_a_parked_training_trip_is_named_not_divided_by(tmp_path):
    """A training trip of 0 m (a parked car's log): route_fit and commute name it in one line;
    commute leaves no output folder behind."""
    import yaml

    trip = read_trip_bag(BAGS / 'hilly_cd' / 'trip_021')
    count = 200
    parked = Trip('trip_parked', np.arange(count, dtype=float), np.zeros(count), np.full(count, trip.latitude_deg[0]),
                  np.full(count, trip.longitude_deg[0]), np.full(count, trip.altitude_m[0]), trip.start_time_ns,
                  trip.source)
    write_trip_bag(parked, tmp_path / 'trip_parked')
    shutil.copytree(BAGS / 'hilly_cd' / 'trip_024', tmp_path / 'trip_024')
    scenario = tmp_path / 'scenario.yaml'
    scenario.write_text(yaml.safe_dump({'route_id': 'hilly_cd', 'training': ['trip_parked'], 'validation': ['trip_024'],
                                        'initial_soc': 0.4, 'final_soc': 0.3}))
    for command in ([executable('phev_planner', 'route_fit'), '--scenario', str(scenario)],
                    [executable('phev_bringup', 'commute'), '--scenario', str(scenario), '--out', str(tmp_path / 'o'),
                     '--no-cache']):
        result = subprocess.run(command, capture_output=True, text=True, timeout=120)
        assert result.returncode == 2 and 'Traceback' not in result.stderr, result.stderr[-3000:]
        assert f"{tmp_path / 'trip_parked'}: length = '0 m': the trip drives less than 100 m" in result.stderr
    assert not (tmp_path / 'o').exists()


def test_a_csv_cell_of_megabytes_is_named_by_its_line(tmp_path):
    rows = segment_rows(5)
    rows[2][4] = '7' * (10 << 20)
    csv = write_csv(tmp_path / 'huge.csv', rows)
    result = subprocess.run([executable('phev_core', 'import_trip'), str(csv), '-o', str(tmp_path / 'bag')],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and 'Traceback' not in result.stderr, result.stderr[-2000:]
    assert f"{csv}: row = 'line 5': cannot be read: field larger than field limit" in result.stderr
    assert not (tmp_path / 'bag').exists()


def test_same_named_trips_get_unique_run_names():
    trips = [Path('/data/monday/trip_01'), Path('/data/tuesday/trip_01'), Path('/data/monday/trip_02')]
    names = run_trip_names(trips)
    assert len(set(names.values())) == 3 and names[trips[2]] == 'trip_02'
    assert names[trips[0]] == 'monday_trip_01' and names[trips[1]] == 'tuesday_trip_01'


def tiny_run_bag(path, route_id, name, trip='trip_x', final_soc=0.5, fuel_kg=0.0, lambda0=-4.0, final_soc_target=0.3):
    """A minimal complete run bag: a plan of ``route_id`` and two plant states, the last
    with ``final_soc`` and ``fuel_kg``."""
    store = typestore()
    route = RouteModel(route_id, np.array([0.0, 100.0]), np.array([10.0, 10.0]), np.array([0.0, 0.0]))
    plan = Plan(route_id, 'detailed', route, 0.5, final_soc_target, soc_reference=np.array([0.5, 0.49]),
                lambda0=lambda0)
    types = store.types
    with BagWriter(path, {PLAN.absolute: (PLAN.type, PLAN.bag_qos()), STATE.absolute: (STATE.type, STATE.bag_qos())},
                   {'phev.run': name, 'phev.strategy': name[len(trip) + 1:], 'phev.trip_bag': trip}) as bag:
        bag.write(PLAN.absolute, plan.serialize(), 0)
        for step in range(2):
            state = types[STATE.type](**{**{f: 0.0 for f in types[STATE.type].__dataclass_fields__
                                             if f not in ('header', 'step', 'engine_on', 'gear', 'engine_starts',
                                                          'fault_flags', 'fault_count', 'trip_finished')},
                                         'header': types['std_msgs/msg/Header'](
                                             stamp=types['builtin_interfaces/msg/Time'](sec=step, nanosec=0),
                                             frame_id='base_link'),
                                         'step': step, 'engine_on': False, 'gear': 1, 'engine_starts': 0,
                                         'fault_flags': 0, 'fault_count': 0, 'trip_finished': step == 1,
                                         'soc': 0.5 if step == 0 else final_soc, 'position_m': 10.0 * step,
                                         'fuel_used_kg': 0.0 if step == 0 else fuel_kg})
            bag.write(STATE.absolute, bytes(store.serialize_cdr(state, STATE.type)), step * 1_000_000_000)


def test_report_refuses_runs_of_two_routes_and_lists_what_never_ran(tmp_path):
    mixed = tmp_path / 'mixed'
    tiny_run_bag(mixed / 'runs' / 'trip_x_cdcs', 'hilly_cd', 'trip_x_cdcs')
    tiny_run_bag(mixed / 'runs' / 'trip_y_cdcs', 'expressway_ab', 'trip_y_cdcs')
    with pytest.raises(InputError, match=r"route_id = \['expressway_ab', 'hilly_cd'\]: runs of different routes"):
        report(mixed)
    partial = tmp_path / 'partial'
    tiny_run_bag(partial / 'runs' / 'trip_x_cdcs', 'hilly_cd', 'trip_x_cdcs')
    specs = [RunSpec(name=f'trip_x_{s}', strategy=s, trip_bag='trip_x', plan_bag='', out_dir='', initial_soc=0.5)
             for s in ('cdcs', 'soc_ref_detailed')]
    write_manifest(partial, 'hilly_cd', specs)
    text, runs, _ = report(partial)
    assert 'NEVER RAN: trip_x_soc_ref_detailed' in text and 'NEVER RAN' in (partial / 'report.md').read_text()


def test_a_run_bag_is_written_under_a_temporary_name_and_a_cut_one_is_never_reported(tmp_path, monkeypatch):
    """The library engine writes a run bag beside its name and renames it when closed: a
    write stopped part-way (Ctrl-C here; a SIGKILL leaves the hidden folder) leaves nothing
    under the run's name, and the report takes a hidden, cut bag for a run that never ran."""
    from phev_comparison.library_engine import drive, vehicle_model, write_run_bag
    from phev_core.bag_writer import RowsBagWriter as Writer
    from phev_core.trip import trip_segment
    from phev_ecms.equivalence import LAWS, LawSettings
    from phev_plant_sim.plant import PlantConfig

    trip = trip_segment(read_trip_bag(BAGS / 'hilly_cd' / 'trip_024'), 20.0)
    run = drive(vehicle_model(), trip, LAWS['cdcs'].from_plan(None, LawSettings()), PlantConfig(initial_soc=0.4))
    route = RouteModel('hilly_cd', np.array([0.0, 100.0]), np.array([10.0, 10.0]), np.array([0.0, 0.0]))
    plan = Plan('hilly_cd', 'detailed', route, 0.4, 0.3, soc_reference=np.array([0.4, 0.3]), lambda0=-5.0)
    runs = tmp_path / 'out' / 'runs'
    seen = []
    real_rows = Writer.write_rows

    def cut(self, rows):
        seen.append((self.path.name, self.file_name, (self.path / 'metadata.yaml').is_file()))
        real_rows(self, rows)
        raise KeyboardInterrupt
    monkeypatch.setattr(Writer, 'write_rows', cut)
    with pytest.raises(KeyboardInterrupt):
        write_run_bag(runs / 'trip_x_cdcs', run, plan, {})
    assert seen and seen[0][0].startswith('.trip_x_cdcs.writing-') and seen[0][1] == 'trip_x_cdcs_0.mcap'
    assert seen[0][2] and list(runs.iterdir()) == []
    monkeypatch.setattr(Writer, 'write_rows', real_rows)
    bag = write_run_bag(runs / 'trip_x_cdcs', run, plan, {})
    assert sorted(p.name for p in runs.iterdir()) == ['trip_x_cdcs'] and (bag / 'trip_x_cdcs_0.mcap').is_file()
    assert [p.name for p in (bag / 'metadata.yaml', ) if 'trip_x_cdcs_0.mcap' in p.read_text()] == ['metadata.yaml']
    # what a SIGKILL of the writer leaves: a hidden, unclosed bag beside the runs
    tiny_run_bag(runs / '.trip_x_soc_ref_detailed.writing-99', 'hilly_cd', 'trip_x_soc_ref_detailed')
    specs = [RunSpec(name=f'trip_x_{s}', strategy=s, trip_bag='trip_x', plan_bag='', out_dir='', initial_soc=0.4)
             for s in ('cdcs', 'soc_ref_detailed')]
    write_manifest(tmp_path / 'out', 'hilly_cd', specs)
    text, reported, _ = report(tmp_path / 'out')
    assert [r.name for r in reported] == ['trip_x_cdcs'] and 'NEVER RAN: trip_x_soc_ref_detailed' in text


@pytest.mark.parametrize('arguments, words', [
    (['-p', 'initial_soc:=1.5'], 'parameter: Parameter initial_soc out of range Min: 0.0, Max: 1.0, value: 1.5'),
    (['-p', 'initial_soc:=0.95', '-p', f"trip_bag:={BAGS / 'hilly_cd' / 'trip_024'}"],
     "parameter: initial_soc = 0.95: outside the vehicle's SoC window battery.soc_min..soc_max = 0.25..0.9"),
    (['-p', 'initial_soc:=abc'], "parameter: Trying to set parameter 'initial_soc' to 'abc' of type 'STRING', "
                                 "expecting type 'DOUBLE'"),
    (['--params-file', '/nonexistent/plant.yaml'], "bad ROS arguments: Couldn't parse params file"),
    (['-p', 'trip_bag:=/nonexistent/bag'], "/nonexistent/bag: bag = '/nonexistent/bag': does not exist"),
])
def test_bad_node_parameters_are_one_line_errors(arguments, words):
    result = subprocess.run([executable('phev_plant_sim', 'plant_node'), '--ros-args', *arguments],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    assert f'plant_node: error: {words}' in result.stderr


@pytest.mark.parametrize('extra, words', [
    (['--utc-offset', '+25:00'], "utc_offset = '+25:00': outside the time zones of the world"),
    (['-o', '/etc/hostname/trip'], "output = '/etc/hostname/trip': cannot create its folder"),
])
def test_bad_import_options_are_one_line_errors(tmp_path, extra, words):
    csv = write_csv(tmp_path / 'trip.csv', segment_rows())
    arguments = [str(csv), '-o', str(tmp_path / 'bag'), '--start-time', '2023-05-10T14:14:22'] + extra
    result = subprocess.run([executable('phev_core', 'import_trip'), *arguments],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    assert words in result.stderr


@pytest.mark.parametrize('metadata', ['rosbag2_bagfile_information: [1, 2', 'something_else: 1\n',
                                      'rosbag2_bagfile_information:\n  custom_data: [a, b]\n'])
def test_an_edited_run_metadata_is_a_one_line_error(tmp_path, metadata):
    tiny_run_bag(tmp_path / 'out' / 'runs' / 'trip_x_cdcs', 'hilly_cd', 'trip_x_cdcs')
    (tmp_path / 'out' / 'runs' / 'trip_x_cdcs' / 'metadata.yaml').write_text(metadata)
    result = subprocess.run([executable('phev_bringup', 'report'), str(tmp_path / 'out')],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'Traceback' not in result.stderr
    assert 'metadata.yaml: rosbag2_bagfile_information' in result.stderr
    assert 'not a rosbag2 metadata file' in result.stderr


@pytest.mark.parametrize('key, value, words', [
    ('route_id', "['a', 'b']", "route_id = ['a', 'b']: expected the route's name, a non-empty string"),
    ('route_id', "''", "route_id = '': expected the route's name"),
    ('synthetic', "'false'", "synthetic = 'false': expected true or false (unquoted)"),
    ('description', '{a: 1}', "description = {'a': 1}: expected a text"),
])
def test_scenario_fields_of_the_wrong_kind_are_named(tmp_path, key, value, words):
    good = load_scenario(BAGS / 'hilly_cd' / 'scenario.yaml')
    fields = {'route_id': 'hilly_cd', 'training': f"[{', '.join(map(str, good.training))}]",
              'validation': f"[{', '.join(map(str, good.validation))}]", 'initial_soc': '0.40', 'final_soc': '0.30',
              key: value}
    path = tmp_path / 'scenario.yaml'
    path.write_text(''.join(f'{name}: {text}\n' for name, text in fields.items()))
    with pytest.raises(InputError) as caught:
        load_scenario(path)
    assert words in str(caught.value) and str(path) in str(caught.value)


def trip_route(tmp_path, edit_metadata=None, garble=None):
    """A route folder with a trip bag trip_a (a real 300 s segment) and its copy trip_b to train on: ``edit_metadata``
    (dict ->
    None) edits its metadata.yaml, ``garble`` (message index, bytes) replaces the raw CDR of
    that /vehicle/twist message. Returns (the route folder, the bag)."""
    import yaml
    from rosbags.rosbag2 import Reader

    route = tmp_path / 'route'
    route.mkdir()
    trip = read_trip_csv(write_csv(tmp_path / 'segment.csv', segment_rows()))
    bag = write_trip_bag(trip, route / 'trip_a')
    if garble is not None:
        with Reader(bag) as reader:
            kinds = {c.topic: c.msgtype for c in reader.connections}
            messages = [(conn.topic, stamp, bytes(raw)) for conn, stamp, raw in reader.messages()]
        twist = [i for i, m in enumerate(messages) if m[0] == '/vehicle/twist']
        topic, stamp, _ = messages[twist[garble[0]]]
        messages[twist[garble[0]]] = (topic, stamp, garble[1])
        custom = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']['custom_data']
        shutil.rmtree(bag)
        with BagWriter(bag, {t: (kinds[t], qos()) for t in kinds}, custom) as writer:
            for topic, stamp, raw in messages:
                writer.write(topic, raw, stamp)
    if edit_metadata is not None:
        metadata = yaml.safe_load((bag / 'metadata.yaml').read_text())
        edit_metadata(metadata['rosbag2_bagfile_information'])
        (bag / 'metadata.yaml').write_text(yaml.safe_dump(metadata))
    write_trip_bag(trip, route / 'trip_b')                   # the untouched training trip
    (route / 'scenario.yaml').write_text('route_id: route\ntraining: [trip_b]\nvalidation: [trip_a]\n'
                                         'initial_soc: 0.4\nfinal_soc: 0.3\n')
    return route, bag


@pytest.mark.parametrize('extra', [b'7' * 5000, b'[' * 5000 + b']' * 5000])
def test_a_trip_bag_metadata_with_a_huge_number_or_deep_nesting_is_named(tmp_path, extra):
    """metadata.yaml with a 5000-digit integer (past Python's digit limit) or lists 5000 deep:
    one line naming the file, never a traceback."""
    route, bag = trip_route(tmp_path)
    with open(bag / 'metadata.yaml', 'ab') as stream:
        stream.write(b'extra: ' + extra + b'\n')
    result = subprocess.run([executable('phev_core', 'trip_summary'), str(route)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode != 0 and 'Traceback' not in result.stderr, result.stderr[-3000:]
    lines = [line for line in result.stderr.splitlines() if 'error' in line]
    assert len(lines) == 1 and f"{bag / 'metadata.yaml'}: file" in lines[0], result.stderr
    assert 'not a readable rosbag2 metadata file' in lines[0]


def test_commute_out_dot_is_refused_in_one_line(tmp_path):
    """--out . (or a folder holding the current one): a run never replaces where it stands."""
    result = subprocess.run([executable('phev_bringup', 'commute'), '--scenario',
                             str(BAGS / 'hilly_cd' / 'scenario.yaml'),
                             '--out', '.', '--force'], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert result.returncode == 2 and 'Traceback' not in result.stderr, result.stderr[-2000:]
    assert f"{tmp_path}: output = '{tmp_path}': is the current folder or holds it" in result.stderr
    assert list(tmp_path.iterdir()) == []


def set_custom(value):
    return lambda info: info.__setitem__('custom_data', value)


@pytest.mark.parametrize('edit, words', [
    (set_custom(['a', 'b']), ['custom_data', "'list'", 'mapping']),
    (set_custom('phev.trip_name=x'), ['custom_data', "'str'", 'mapping']),
    (set_custom({'phev.trip_name': {'nested': 1}}), ['custom_data.phev.trip_name', "'dict'", 'plain']),
    (set_custom({'phev.start_time_known': 'maybe'}), ['custom_data.phev.start_time_known', "'maybe'",
                                                      "'true' or 'false'"]),
    (lambda info: info.pop('custom_data'), None),
])
def test_trip_bags_with_custom_data_of_the_wrong_shape_are_named(tmp_path, edit, words):
    route, bag = trip_route(tmp_path, edit)
    result = subprocess.run([executable('phev_core', 'trip_summary'), str(route)], capture_output=True, text=True,
                            timeout=120)
    if words is None:           # no custom_data at all is a bag of another tool: read, named by its folder
        assert result.returncode == 0 and 'trip_a' in result.stdout, result.stderr
        return
    assert result.returncode != 0 and 'Traceback' not in result.stderr, result.stderr
    line = [line for line in result.stderr.splitlines() if 'error' in line]
    assert len(line) == 1 and str(bag / 'metadata.yaml') in line[0], result.stderr
    for word in words:
        assert word in line[0], line[0]


@pytest.mark.parametrize('raw', [b'\x00\x01\x00\x00\x07', b'garbage bytes of no message at all' * 3])
def test_a_trip_bag_message_that_is_not_cdr_is_named_by_topic_index_and_time(tmp_path, raw):
    route, bag = trip_route(tmp_path, garble=(7, raw))
    with pytest.raises(InputError) as caught:
        read_trip_bag(bag)
    text = str(caught.value)
    assert '/vehicle/twist' in text and 'message 7 at log time' in text and 'geometry_msgs/msg/TwistStamped' in text
    result = subprocess.run([executable('phev_core', 'trip_summary'), str(route)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode != 0 and 'Traceback' not in result.stderr
    assert 'message 7 at log time' in result.stderr and str(bag) in result.stderr


def test_a_trip_bag_read_as_whole_arrays_equals_rosbags_message_by_message():
    """The fast reader (one numpy decode per topic) against rosbags' own deserializer."""
    from phev_core.trip_bag import _samples_as_arrays, _samples_one_by_one

    for bag in (BAGS / 'hilly_cd' / 'trip_024', BAGS / 'gothenburg_commute' / 'synthetic_00'):
        fast, slow = _samples_as_arrays(bag), _samples_one_by_one(bag)
        assert fast is not None
        for a, b in zip(fast, slow):
            assert np.array_equal(np.asarray(a), np.asarray(b))


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MB tmpfs (a full disk within reach); needs root to mount, as on the CI machine."""
    import os

    mount = tmp_path / 'disk'
    mount.mkdir()
    if os.geteuid() != 0 or subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=1m', 'tmpfs', str(mount)],
                                           capture_output=True).returncode != 0:
        pytest.skip('mounting a small tmpfs needs root')
    try:
        yield mount
    finally:
        subprocess.run(['umount', '-l', str(mount)], capture_output=True)


def test_a_full_disk_is_refused_before_the_runs_and_a_report_is_never_left_empty(small_disk):
    # commute: refused up front, naming what it needs and what is free; nothing left behind
    out = small_disk / 'out'
    result = subprocess.run([executable('phev_bringup', 'commute'), '--scenario',
                             str(BAGS / 'hilly_cd' / 'scenario.yaml'),
                             '--out', str(out), '--trips', '1', '--max-duration', '40'], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 2 and 'Traceback' not in result.stderr, result.stderr[-2000:]
    assert 'needs about' in result.stderr and f'MB for {len(TABLE3_STRATEGIES)} run bags, its disk has' in result.stderr
    assert not out.exists()
    # report: its run bags fill the disk; report.md cannot be written: one line, and the report of
    # before stays whole (written to a temporary beside it and moved into place)
    folder = small_disk / 'done'
    tiny_run_bag(folder / 'runs' / 'trip_x_cdcs', 'hilly_cd', 'trip_x_cdcs')
    (folder / 'report.md').write_text('the report of yesterday\n')
    filler = small_disk / 'filler'
    try:
        with open(filler, 'wb', buffering=0) as stream:
            while True:
                stream.write(b'\0' * 4096)
    except OSError:                 # full
        pass
    result = subprocess.run([executable('phev_bringup', 'report'), str(folder)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 2 and 'Traceback' not in result.stderr, result.stderr[-2000:]
    assert f"{folder / 'report.md'}: file" in result.stderr
    assert 'cannot be written: No space left on device' in result.stderr
    assert (folder / 'report.md').read_text() == 'the report of yesterday\n'
    assert not [p for p in folder.iterdir() if '.writing-' in p.name]


def test_a_run_bag_that_fills_the_disk_is_removed_and_named(small_disk):
    """The library engine's bag writer on a disk that fills mid-bag: a WriteError naming the
    bag, and no cut bag left for a reader to trip on."""
    from phev_comparison.library_engine import drive, vehicle_model, write_run_bag
    from phev_core.errors import WriteError
    from phev_core.trip import trip_segment
    from phev_ecms.equivalence import LAWS, LawSettings
    from phev_plant_sim.plant import PlantConfig

    model = vehicle_model()
    trip = trip_segment(read_trip_bag(BAGS / 'hilly_cd' / 'trip_024'), 120.0)      # a 4.5 MB bag, 1 MB disk
    run = drive(model, trip, LAWS['cdcs'].from_plan(None, LawSettings()), PlantConfig(initial_soc=0.4))
    route = RouteModel('hilly_cd', np.array([0.0, 100.0]), np.array([10.0, 10.0]), np.array([0.0, 0.0]))
    plan = Plan('hilly_cd', 'detailed', route, 0.4, 0.3, soc_reference=np.array([0.4, 0.3]), lambda0=-5.0)
    with pytest.raises(WriteError) as caught:
        write_run_bag(small_disk / 'run', run, plan, {})
    assert str(small_disk / 'run') in str(caught.value) and 'No space left on device' in str(caught.value)
    assert not (small_disk / 'run').exists()
