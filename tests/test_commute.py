"""End to end: the commute runner through the real nodes, the recorder and the report."""

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from ament_index_python.packages import get_package_prefix

from conftest import BAGS
from phev_core.trip_bag import read_trip_bag
from phev_comparison.report import read_run

# end to end: the executables as separate processes (`make test-fast` leaves them out)
pytestmark = pytest.mark.end_to_end

COMMUTE = Path(get_package_prefix('phev_bringup')) / 'lib' / 'phev_bringup' / 'commute'
SCENARIO = BAGS / 'hilly_cd' / 'scenario.yaml'


def decoded(bag_dir):
    """Every message of a run bag, read with the mcap reader and mcap-ros2-support."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    topics = {}
    with open(bag_dir / info['relative_file_paths'][0], 'rb') as stream:
        for schema, channel, _, msg in make_reader(stream,
                                                   decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            topics.setdefault(channel.topic, []).append(msg)
    return info, topics


@pytest.fixture(scope='module')
def commute_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('commute') / 'out'
    result = subprocess.run([str(COMMUTE), '--scenario', str(SCENARIO), '--out', str(out), '--trips', '1',
                             '--max-duration', '40'], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    return out, result.stdout


STRATEGIES = ('soc_ref_detailed', 'soc_ref_simplified', 'cost_to_go', 'cost_to_go_pi', 'soc_ref_detailed_cal',
              'soc_ref_simplified_cal', 'cost_to_go_cal', 'soc_ref_detailed_preview', 'cdcs')


def test_every_default_strategy_runs_and_is_recorded(commute_run):
    out, stdout = commute_run
    runs = sorted(p.name for p in (out / 'runs').iterdir())
    assert runs == sorted(f'trip_024_{s}' for s in STRATEGIES)
    assert '9 of 9 runs complete' in stdout
    assert '[1 of 9 runs done, ' in stdout and '[9 of 9 runs done, ' in stdout and 's to go]' in stdout   # progress
    # the preview's plan: the detailed plan calibrated for its ECMS, in a folder of its own
    assert 'training fuel at x_f' in stdout.split('(ECMS preview)')[0].splitlines()[-1]
    assert (out / 'plans' / 'detailed_preview' / 'metadata.yaml').is_file()
    # on the training trips' objective (the calibration's: fuel at x_f plus the penalty of a
    # miss), the preview's best is no worse than the paper ECMS's best with the same plan
    best = lambda name: min(float(row.split(',')[2]) for row in
                            (out / 'plans' / f'{name}_calibration.csv').read_text().splitlines()[1:])
    assert best('detailed_preview') <= best('detailed')
    # each plan calibrated on the 3 training trips, its grid and scores beside it
    for method in ('detailed', 'simplified', 'dp'):
        assert f'calibrated {method} on 3 training trips: price scale' in stdout
        scores = (out / 'plans' / f'{method}_calibration.csv').read_text().splitlines()
        assert scores[0].startswith('price_scale,fuel_at_x_f_kg')
        scales = [float(row.split(',')[0]) for row in scores[1:]]
        # the paper's law (0), the coarse grid, a step beyond each edge its best reached, then +-0.1, +-0.05
        assert scales[:6] == [0.0, 0.6, 0.8, 1.0, 1.2, 1.4], scales
        beyond = scales[6:-4]
        assert all(abs(b - a) == pytest.approx(0.2) for a, b in zip([1.4] + beyond, beyond)) or \
            all(abs(b - a) == pytest.approx(0.2) for a, b in zip([0.6] + beyond, beyond)), scales
        assert len(scales) == 6 + len(beyond) + 4
    for name in runs:
        info, topics = decoded(out / 'runs' / name)
        counts = {t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']}
        states, commands = topics['/phev/plant/state'], topics['/phev/ecms/command']
        assert counts['/phev/plant/state'] == len(states) == 4001 and len(commands) == len(states)
        assert [s.step for s in states] == list(range(4001)) and states[-1].trip_finished
        assert [c.step for c in commands] == [s.step for s in states]          # each state answered
        assert not any(c.fallback for c in commands)
        assert len(topics['/phev/plan']) == 1
        method = topics['/phev/plan'][0].method
        assert method == {'soc_ref_detailed': 0, 'soc_ref_simplified': 1, 'cost_to_go': 2, 'cost_to_go_pi': 2,
                          'soc_ref_detailed_cal': 0, 'soc_ref_simplified_cal': 1, 'cost_to_go_cal': 2,
                          'soc_ref_detailed_preview': 0, 'cdcs': 0}[name[9:]]
        # the plan carries its calibration; the calibrated laws' commands say so in their strategy id
        assert topics['/phev/plan'][0].calibration_trips == 3
        if name.endswith('_cal') or name.endswith('_preview'):
            assert {c.strategy for c in commands} == {4 if 'soc_ref' in name else 5}


def test_the_dp_over_the_trips_demands_on_request_and_only_the_plans_the_strategies_follow(tmp_path):
    """--strategies cost_to_go_expected_cal,cdcs: the 'dp_expected' plan (the DP over the
    training trips' demands) is computed and calibrated, the detailed plan CDCS reads is
    computed but not calibrated (no calibrated law follows it), the others not at all; the
    run follows plan method 3 with the calibrated DP law, and the report names the row."""
    out = tmp_path / 'out'
    result = subprocess.run([str(COMMUTE), '--scenario', str(SCENARIO), '--out', str(out), '--trips', '1',
                             '--max-duration', '40', '--no-bound', '--strategies', 'cost_to_go_expected_cal,cdcs'],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert sorted(p.name for p in (out / 'plans').iterdir()) == ['detailed', 'dp_expected',
                                                                 'dp_expected_calibration.csv']
    assert 'calibrated dp_expected on 3 training trips: price scale' in result.stdout
    assert 'calibrated detailed' not in result.stdout
    _, topics = decoded(out / 'runs' / 'trip_024_cost_to_go_expected_cal')
    assert [p.method for p in topics['/phev/plan']] == [3] and topics['/phev/plan'][0].calibration_trips == 3
    assert {c.strategy for c in topics['/phev/ecms/command']} == {5} and \
        not any(c.fallback for c in topics['/phev/ecms/command'])
    assert '| DP expected cost-to-go, calibrated |' in (out / 'report.md').read_text()


def test_report_numbers_match_the_bags(commute_run):
    out, stdout = commute_run
    text = (out / 'report.md').read_text()
    assert 'SoC-ref detailed' in text and 'CDCS' in text and 'fuel at x_f vs CDCS' in text
    assert 'model vs plant: fuel, Ah, net SoC drop' in text          # the quasi-static model along each run
    for png in ('fig_speed.png', 'fig_soc_reference.png', 'fig_soc.png'):
        assert (out / png).stat().st_size > 10000
    # the hindsight bound: a row of the table and of the CSV, from out/bounds (the DP on the 40 s driven)
    bound = yaml.safe_load((out / 'bounds' / 'trip_024.json').read_text())
    assert bound['stages'] == 40 and bound['final_soc'] >= 0.30 and 'hindsight bound (DP on the plant physics' in text
    # the constant-lambda oracle: a row too, from out/oracle, and its lambda* in the price-of-charge table
    oracle = yaml.safe_load((out / 'oracle' / 'trip_024.json').read_text())
    assert 'constant-lambda oracle' in text and '## Price of charge' in text and f"{oracle['lambda_star']:.3f}" in text
    assert "share of the oracle's fuel saving" in text
    # the bound's decisions replayed in the plant: a row beside the bound, within 2 % of its fuel
    replay = yaml.safe_load((out / 'bound_replay' / 'trip_024.json').read_text())
    assert "hindsight bound's decisions replayed in the plant" in text and replay['gears'] == 'plant schedule'
    assert replay['fuel_kg'] == pytest.approx(bound['fuel_kg'], rel=0.02, abs=2e-4)
    assert '## Loss ledger' in text and (out / 'fig_ledger.png').stat().st_size > 10000
    lines = (out / 'report.csv').read_text().splitlines()
    header, csv_rows = lines[0].split(','), lines[1:]
    assert len(csv_rows) == 12            # 9 strategies, the bound, its replay and the oracle
    bound_row = next(row.split(',') for row in csv_rows if row.startswith('trip_024_hindsight_bound,'))
    assert float(bound_row[6]) == pytest.approx(bound['ah_throughput'], rel=1e-6)
    oracle_row = next(row.split(',') for row in csv_rows if row.startswith('trip_024_constant_lambda_oracle'))
    assert float(oracle_row[7]) == pytest.approx(oracle['fuel_kg'], rel=1e-6)
    fuel_energy = header.index('ledger_fuel_chemical_j')
    for row in csv_rows:
        cells = row.split(',')
        if cells[1] in ('hindsight_bound', 'constant_lambda_oracle', 'hindsight_bound_replay'):
            continue
        info, topics = decoded(out / 'runs' / cells[0])
        states = topics['/phev/plant/state']
        # the run's ledger (its bag's custom data): the fuel's energy is the fuel burnt at 42.6 MJ/kg
        assert float(cells[fuel_energy]) == pytest.approx(states[-1].fuel_used_kg * 42.6e6, rel=1e-6, abs=1e-3)
        assert float(cells[7]) == pytest.approx(states[-1].fuel_used_kg, rel=1e-4, abs=1e-7)
        assert float(cells[6]) == pytest.approx(states[-1].ah_throughput_ah, rel=1e-4)
        assert float(cells[8]) == pytest.approx(states[-1].soc, abs=1e-5)
        assert int(cells[11]) == states[-1].engine_starts
        speed = np.array([s.speed_mps for s in states])
        reference = np.array([s.speed_reference_mps for s in states])
        assert float(cells[12]) == pytest.approx(np.sqrt(np.mean((speed - reference) ** 2)) * 3.6, rel=1e-3, abs=1e-4)


def test_a_second_commute_reuses_the_plans_and_yardsticks_and_reports_the_same(commute_run, tmp_path):
    out, stdout = commute_run
    again = subprocess.run([str(COMMUTE), '--scenario', str(SCENARIO), '--out', str(tmp_path / 'again'), '--trips',
                            '1', '--max-duration', '40'], capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    cache = os.environ['PHEV_CACHE_DIR']
    assert f"cache {cache}: reused plan 4 of 4, yardsticks 1 of 1" in again.stdout
    assert 'closed-loop runs' in again.stdout and again.stdout.count("[cached]") >= 4 + 3
    assert (tmp_path / 'again' / 'report.csv').read_text() == (out / 'report.csv').read_text()
    for name in ('detailed_calibration.csv', 'detailed_preview_calibration.csv'):
        assert (tmp_path / 'again' / 'plans' / name).read_text() == (out / 'plans' / name).read_text()


def test_existing_output_and_missing_bags_are_refused(commute_run, tmp_path):
    out, _ = commute_run
    result = subprocess.run([str(COMMUTE), '--scenario', str(SCENARIO), '--out', str(out)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and 'exists already; use --force' in result.stderr
    scenario = tmp_path / 'scenario.yaml'
    scenario.write_text(yaml.safe_dump({'route_id': 'x', 'training': ['nowhere'], 'validation': ['nowhere'],
                                        'initial_soc': 0.5, 'final_soc': 0.3}))
    result = subprocess.run([str(COMMUTE), '--scenario', str(scenario), '--out', str(tmp_path / 'o')],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "training = 'nowhere': no trip bag at" in result.stderr
    assert 'Traceback' not in result.stderr
    # a scenario whose SoC window leaves the vehicle's: named with the vehicle's limit
    data = yaml.safe_load(SCENARIO.read_text())
    data.update(training=[str(SCENARIO.parent / t) for t in data['training']],
                validation=[str(SCENARIO.parent / t) for t in data['validation']], initial_soc=0.97)
    scenario.write_text(yaml.safe_dump(data))
    for command in ([str(COMMUTE), '--scenario', str(scenario), '--out', str(tmp_path / 'w')],
                    [str(Path(get_package_prefix('phev_planner')) / 'lib' / 'phev_planner' / 'plan'),
                     '--scenario', str(scenario), '--out', str(tmp_path / 'w')]):
        result = subprocess.run(command, capture_output=True, text=True, timeout=120)
        assert result.returncode == 2 and 'initial_soc = 0.97: above battery.soc_max = 0.9' in result.stderr, \
            result.stderr
        assert 'Traceback' not in result.stderr and not (tmp_path / 'w').exists()
    # an argument value out of range: one line from the parser, before anything runs (the
    # parser's other cases in-process: test_argument_values_out_of_range_are_refused_by_the_parser)
    result = subprocess.run([str(COMMUTE), '--scenario', str(SCENARIO), '--out', str(tmp_path / 'r'), '--kp', 'nan'],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and result.stderr.strip().splitlines()[-1].startswith(
        'commute: error: argument --kp') and 'expected a finite number' in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr and not (tmp_path / 'r').exists()
    # a bad disturbance: through the executable once, the parser's other cases in-process
    result = subprocess.run([str(COMMUTE), '--scenario', str(SCENARIO), '--out', str(tmp_path / 'r'),
                             '--disturbance', 'nan:10'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and result.stderr.strip().splitlines() == [
        "commute: error: --disturbance: disturbance = 'nan:10': expected POSITION_M:DURATION_S[:AUX_W], "
        "finite non-negative numbers, a duration above 0"], result.stderr
    assert not (tmp_path / 'r').exists()


@pytest.mark.parametrize('flag, value, text', [('--max-duration', '-5', 'expected at least 0 (0 = whole trips)'),
                                               ('--max-duration', 'nan', 'expected a finite number'),
                                               ('--kp', 'inf', 'expected a finite'),
                                               ('--kp', '-5', 'expected at least 0'),
                                               ('--ki', 'nan', 'expected a finite number'),
                                               ('--trips', '-1', 'at least 0'), ('--jobs', '0', 'at least 1')])
def test_argument_values_out_of_range_are_refused_by_the_parser(flag, value, text, capsys, tmp_path):
    from phev_comparison.cli.commute import build_parser

    with pytest.raises(SystemExit) as stop:
        build_parser().parse_args(['--scenario', str(SCENARIO), '--out', str(tmp_path / 'r'), flag, value])
    error = capsys.readouterr().err
    assert stop.value.code == 2 and f"argument {flag}" in error and text in error, error
    assert not (tmp_path / 'r').exists()


@pytest.mark.parametrize('value', ['100:inf', '100:-5', '-1:10', '100:0', '100:10:nan', '100:10:-1', '100', 'a:b',
                                   '1:2:3:4'])
def test_a_bad_disturbance_is_refused(value):
    from phev_comparison.cli.commute import parse_disturbance
    from phev_core.errors import InputError

    with pytest.raises(InputError, match='expected POSITION_M:DURATION_S'):
        parse_disturbance(value)


def test_a_disturbance_is_read_with_its_default_aux_power():
    from phev_comparison.cli.commute import parse_disturbance

    assert parse_disturbance('200:30') == (200.0, 30.0, 0.0)
    assert parse_disturbance('0:1.5:1000') == (0.0, 1.5, 1000.0)


def test_a_run_killed_mid_trip_leaves_a_readable_bag(tmp_path):
    out = tmp_path / 'out'
    process = subprocess.Popen([str(COMMUTE), '--scenario', str(SCENARIO), '--out', str(out), '--trips', '1',
                                '--strategies', 'cdcs', '--jobs', '1', '--engine', 'ros', '--max-duration', '300',
                                '--no-bound'], stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT,
                               text=True, start_new_session=True)
    bag = out / 'runs' / 'trip_024_cdcs'
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if bag.is_dir() and any(bag.glob('*.mcap')) and next(bag.glob('*.mcap')).stat().st_size > 300_000:
            break
        time.sleep(0.2)
    else:
        process.kill()
        pytest.fail('the run did not start recording')
    os.killpg(process.pid, signal.SIGINT)            # Ctrl-C to the runner and its run process
    process.wait(timeout=60)
    info, topics = decoded(bag)                        # closed: the mcap reader reads it whole
    states = topics['/phev/plant/state']
    assert len(states) > 500 and not states[-1].trip_finished
    assert info['topics_with_message_count'][1]['message_count'] == len(states)
    run = read_run(bag, 37.0)
    assert not run.complete and 'stopped before the end' in run.problem


def test_launch_file_describes_the_nodes_with_the_scenario_soc():
    launch = pytest.importorskip('launch', reason='ROS 2 launch is not installed here (no launch wheel on PyPI)')
    pytest.importorskip('launch_ros')
    import importlib.util

    import launch_ros.actions

    path = Path(get_package_prefix('phev_bringup')) / 'share' / 'phev_bringup' / 'launch' / 'commute.launch.py'
    spec = importlib.util.spec_from_file_location('commute_launch', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    context = launch.LaunchContext()
    for name, value in (('scenario', str(SCENARIO)), ('trip_bag', str(BAGS / 'hilly_cd' / 'trip_024')),
                        ('strategy', 'soc_reference'), ('method', 'detailed'), ('initial_soc', ''),
                        ('record', '/tmp/x')):
        context.launch_configurations[name] = value
    actions = module.nodes(context)
    nodes = [a for a in actions if isinstance(a, launch_ros.actions.Node)]
    assert sorted(n.node_executable for n in nodes) == ['ecms_node', 'planner_node', 'plant_node', 'recorder']
    plant = next(n for n in nodes if n.node_executable == 'plant_node')
    ecms = next(n for n in nodes if n.node_executable == 'ecms_node')
    # the launch ends with the trip: the plant's exit, and no other node's, emits Shutdown
    from launch.events.process import ProcessExited

    (ends,) = [a.event_handler for a in actions if isinstance(a, launch.actions.RegisterEventHandler)]
    exited = lambda node: ProcessExited(action=node, name=node.node_executable, cmd=[node.node_executable], cwd=None,
                                        env=None, pid=1, returncode=0)
    assert ends.matches(exited(plant)) and not ends.matches(exited(ecms))
    emitted = ends.handle(exited(plant), context)
    assert [type(a.event).__name__ for a in emitted if isinstance(a, launch.actions.EmitEvent)] == ['Shutdown']
    # launch_ros keeps a node's parameters normalised (keys and values as substitutions);
    # evaluated in the context they are the plain values the node gets
    utilities = pytest.importorskip('launch_ros.utilities')
    evaluated = {}
    for item in utilities.evaluate_parameters(context, plant._Node__parameters):
        if isinstance(item, dict):
            evaluated.update(item)
    assert evaluated['initial_soc'] == pytest.approx(0.40)


def test_disturbance_experiment_replans_after_the_jam(tmp_path):
    out = tmp_path / 'jam'
    result = subprocess.run([str(COMMUTE), '--scenario', str(SCENARIO), '--out', str(out), '--trips', '1',
                             '--max-duration', '60', '--disturbance', '200:30:1000'],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    assert sorted(p.name for p in (out / 'runs').iterdir()) == [
        'trip_024_cost_to_go', 'trip_024_soc_ref_detailed', 'trip_024_soc_ref_replan']
    _, replanned = decoded(out / 'runs' / 'trip_024_soc_ref_replan')
    plans = replanned['/phev/plan']
    assert len(plans) == 2                                                   # the initial plan and the re-plan
    assert plans[1].initial_soc < plans[0].initial_soc                       # from the SoC after the jam
    _, plain = decoded(out / 'runs' / 'trip_024_soc_ref_detailed')
    assert len(plain['/phev/plan']) == 1
    states = plain['/phev/plant/state']
    stopped = [s for s in states if s.speed_mps == 0.0]
    assert len(stopped) >= 2900                                              # 30 s standing at 100 Hz
    text = (out / 'report.md').read_text()
    assert '## Disturbance (paper Sec. 6)' in text and 'SoC-ref re-planned after the jam' in text


def test_standstill_is_inserted_at_the_slowest_nearby_point():
    from phev_core.trip import with_standstill

    trip = read_trip_bag(BAGS / 'hilly_cd' / 'trip_024')
    jammed, start, position = with_standstill(trip, 4000.0, 600.0)
    assert abs(position - 4000.0) <= 300.0
    assert 600.0 < jammed.duration_s - trip.duration_s < 600.0 + 60.0        # the jam plus the ramps
    standing = (jammed.time_s >= start) & (jammed.time_s <= start + 600.0)
    assert np.all(jammed.speed_mps[standing] == 0.0)
    assert 0 < jammed.length_m - trip.length_m < 300.0                        # the brake and launch ramps
    ramps = (jammed.time_s > start - 20.0) & (jammed.time_s < start + 630.0)
    rates = np.diff(jammed.speed_mps[ramps]) / np.diff(jammed.time_s[ramps])
    assert rates.min() >= -1.5 - 1e-9 and rates.max() <= 1.0 + 1e-9          # brake 1.5, launch 1.0 m/s^2


@pytest.mark.parametrize('signum, to_group, code, words', [
    (signal.SIGINT, True, 130, 'commute: interrupted'),
    (signal.SIGTERM, False, 143, 'commute: stopped by SIGTERM'),
    (signal.SIGKILL, False, -signal.SIGKILL, None)])
def test_a_stopped_commute_ends_its_workers(tmp_path, signum, to_group, code, words):
    """Ctrl-C reaches the whole process group (commute and its yardstick workers); SIGTERM
    or SIGKILL reach commute alone, as `kill` or a job scheduler sends them. Commute says
    it stopped and exits 128 + the signal (SIGKILL: it cannot); no worker prints a traceback
    or outlives it. The default scenario's first trip, uncached (its bound takes seconds, its
    plans are calibrated on 5 training trips meanwhile): 3 s after its yardstick worker and
    the pool's resource tracker appear beside it, the commute is at work, with the
    calibration's oracles on worker threads (which used to run on for a minute after Ctrl-C)."""
    out = tmp_path / 'out'
    process = subprocess.Popen([str(COMMUTE), '--scenario', str(BAGS / 'gothenburg_commute' / 'scenario.yaml'),
                                '--out', str(out), '--trips', '1', '--no-cache'], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=interruptible,
                               env=dict(os.environ, PYTHONFAULTHANDLER='1'))

    def group():
        return subprocess.run(['pgrep', '-g', str(process.pid)], capture_output=True, text=True).stdout.split()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(group()) < 3 and process.poll() is None:
        time.sleep(0.2)
    time.sleep(3.0)                                 # the yardstick workers are at work
    assert len(group()) >= 3 and process.poll() is None, 'no yardstick worker was running'
    if to_group:
        os.killpg(process.pid, signum)
    else:
        os.kill(process.pid, signum)
    try:
        _, err = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:               # where it waits: every thread's stack (faulthandler)
        os.killpg(process.pid, signal.SIGABRT)
        _, err = process.communicate(timeout=30)
        pytest.fail(f"commute still running 60 s after {signal.Signals(signum).name}:\n{err[-12000:]}")
    assert process.returncode == code, err[-3000:]
    assert 'Traceback' not in err, err[-4000:]
    if words:
        assert words in err, err[-4000:]
    deadline = time.monotonic() + 10.0             # nothing of the group is left (a terminated
    while time.monotonic() < deadline:             # worker may show as a zombie until init reaps it)
        left = subprocess.run(['ps', '-o', 'pid=,stat=', '-g', str(process.pid)], capture_output=True, text=True)
        if all(line.split()[1].startswith('Z') for line in left.stdout.splitlines() if line.strip()):
            break
        time.sleep(0.2)
    else:
        left = subprocess.run(['ps', '-o', 'pid,stat,cmd', '-g', str(process.pid)], capture_output=True, text=True)
        pytest.fail(f"processes of commute's group left 10 s after {signal.Signals(signum).name}:\n{left.stdout}")


def interruptible():
    """In a child before exec: SIGINT to its default, so that Python installs its Ctrl-C
    handler even where the test runs with SIGINT ignored (a background job of a shell
    without job control, as a CI script may start it: the commute then ran to its end)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def layout_paths(layout):
    """Every message path a Foxglove layout names: (panel, role, path), role 'y' for a
    plotted or state series, 'x' for a plot's x axis, 'raw' for a raw-message topic."""
    for panel, config in layout['configById'].items():
        for series in config.get('paths', []):
            yield panel, 'y', series['value']
        if 'xAxisPath' in config:
            yield panel, 'x', config['xAxisPath']['value']
        if 'topicPath' in config:
            yield panel, 'raw', config['topicPath']


def evaluate_message_path(path, messages_by_topic):
    """A Foxglove message path (``/topic.field.field`` with an optional ``[:]`` or ``[n]``
    after a field; Foxglove's message-path syntax, the subset the layout uses) evaluated on
    the first message of its topic, as Studio does for the current message: the value, or
    the list a ``[:]`` yields. The topic is the longest prefix that names a topic (topic
    names hold '/', fields hold '.')."""
    import re

    grammar = re.compile(r'^(?P<topic>/[A-Za-z0-9_/]+)(?P<fields>(\.[A-Za-z_][A-Za-z0-9_]*(\[(:|\d+)\])?)*)$')
    match = grammar.match(path)
    assert match, f"{path}: not a message path"
    topic = match['topic']
    assert topic in messages_by_topic, f"{path}: topic {topic} is not in the bags ({sorted(messages_by_topic)})"
    value = messages_by_topic[topic][0]
    for name, index in re.findall(r'\.([A-Za-z_][A-Za-z0-9_]*)(?:\[(:|\d+)\])?', match['fields']):
        assert hasattr(value, name), f"{path}: {type(value).__name__} has no field {name}"
        value = getattr(value, name)
        if index == ':':
            value = list(value)
        elif index:
            value = value[int(index)]
    return value


def is_number(value):
    import numbers

    return isinstance(value, (numbers.Real, bool, np.bool_)) and not isinstance(value, (str, bytes))


def test_the_foxglove_layout_s_paths_yield_what_its_panels_plot(commute_run):
    """phev_bringup's Foxglove layout, each message path evaluated by the message-path
    syntax against a real run bag and the bound's bag beside it: a time plot's series and
    a state-transition's values are numbers per message (a path to an array or a message
    plots nothing); the plan panel plots an array against an array of the same length (its
    x axis 'currentCustom': the current message's path); the raw panel's topic has
    messages. Each panel of the tree is configured and titled the way Studio reads a title;
    every recorded topic is shown; the bound's bag holds the bound's SoC trajectory."""
    import json

    from ament_index_python.packages import get_package_share_directory
    from rosbags.rosbag2 import Reader

    from phev_core.bag_types import typestore

    out, _ = commute_run
    layout = json.loads((Path(get_package_share_directory('phev_bringup')) / 'foxglove' /
                         'run_bag_layout.json').read_text())

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node['first']) + leaves(node['second'])
    assert sorted(leaves(layout['layout'])) == sorted(layout['configById'])
    store = typestore()
    messages = {}
    for bag in (out / 'runs' / 'trip_024_soc_ref_detailed', out / 'bounds' / 'trip_024'):
        with Reader(bag) as reader:
            for connection, _, raw in reader.messages():
                if len(messages.setdefault(connection.topic, [])) < 3:
                    messages[connection.topic].append(store.deserialize_cdr(raw, connection.msgtype))
    shown = set()
    for panel, role, path in layout_paths(layout):
        config = layout['configById'][panel]
        kind = panel.split('!')[0]
        assert config.get('foxglovePanelTitle'), f"{panel}: no foxglovePanelTitle (the title Studio shows)"
        if role == 'raw':
            assert path in messages and messages[path], f"{panel}: {path} has no messages"
            assert config.get('expansion', 'all') in ('all', 'none'), f"{panel}: expansion {config['expansion']!r}"
            shown.add(path)
            continue
        value = evaluate_message_path(path, messages)
        shown.add(path.split('.')[0])
        if kind == 'Plot' and config.get('xAxisVal') == 'currentCustom':
            assert isinstance(value, list) and value and all(is_number(v) for v in value), \
                f"{panel}: {path} yields {type(value).__name__}, not an array of numbers"
            x = evaluate_message_path(config['xAxisPath']['value'], messages)
            assert isinstance(x, list) and len(x) == len(value), f"{panel}: x and y arrays differ in length"
        else:
            assert kind in ('Plot', 'StateTransitions') and config.get('xAxisVal', 'timestamp') == 'timestamp'
            assert is_number(value), f"{panel}: {path} yields {type(value).__name__}, not a number"
    assert shown == set(messages)                    # every recorded topic is shown
    # the bound's bag: its SoC every 10 s of sim time, the trajectory of bounds/trip_024.json
    bound = yaml.safe_load((out / 'bounds' / 'trip_024.json').read_text())
    with Reader(out / 'bounds' / 'trip_024') as reader:
        samples = [(t, store.deserialize_cdr(raw, c.msgtype).data) for c, t, raw in reader.messages()]
    assert [t for t, _ in samples] == [i * 10_000_000_000 for i in range(len(bound['soc']))]
    assert [x for _, x in samples] == bound['soc']


def test_the_message_path_evaluator_refuses_what_studio_would_not_plot():
    """The test's evaluator itself: the three paths the layout once held plot nothing."""
    from types import SimpleNamespace

    messages = {'/phev/hindsight/soc': [SimpleNamespace(data=0.5)],
                '/phev/plan': [SimpleNamespace(soc_reference=np.array([0.5, 0.4]))]}
    assert not is_number(evaluate_message_path('/phev/hindsight/soc', messages))
    assert not is_number(evaluate_message_path('/phev/plan.soc_reference', messages))
    assert evaluate_message_path('/phev/plan.soc_reference[:]', messages) == [0.5, 0.4]
    assert evaluate_message_path('/phev/hindsight/soc.data', messages) == 0.5


def test_the_results_page_shows_the_report_s_figures(commute_run, tmp_path):
    """tools/results.py on a commute output: each strategy's change against CDCS and its
    share of the bound's saving are the report's own cells (one place computes a share), and
    the FASTSim check of the road loads has a row per shipped validation trip."""
    import sys

    out, _ = commute_run
    page = tmp_path / 'results.md'
    tool = Path(__file__).resolve().parents[1] / 'tools' / 'results.py'
    result = subprocess.run([sys.executable, str(tool), '--out-root', str(out.parent), '--routes', out.name,
                             '--fastsim-seconds', '20', '--output', str(page)], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    report_rows = {cells[1].strip(): [c.strip() for c in cells[1:-1]] for cells in
                   (line.split('|') for line in (out / 'report.md').read_text().splitlines()) if len(cells) > 17}
    header = report_rows['strategy']
    change, bound = header.index('fuel at x_f vs CDCS'), header.index("share of the bound's fuel saving")
    text = page.read_text()
    sections = text.split('## ')
    fuel = next(s for s in sections if s.startswith('Fuel at x_f against CDCS'))
    shares = next(s for s in sections if s.startswith("Share of the hindsight bound's saving"))
    for label in ('SoC-ref detailed, calibrated', 'SoC-ref detailed, calibrated, 30 s preview'):
        row = report_rows[label]
        assert f"| {label} | {row[change]} |" in fuel
        assert f"| {label} | {row[bound]} |" in shares
    road_loads = next(s for s in sections if s.startswith('The road loads against FASTSim'))
    validation = [(path.parent.name, name) for path in sorted(BAGS.glob('*/scenario.yaml'))
                  for name in yaml.safe_load(path.read_text())['validation']]
    rows = [line.split(' | ')[:2] for line in road_loads.splitlines() if line.startswith('| ') and ' / ' in line]
    assert [(route.strip('| '), trip) for route, trip in rows] == validation
    # with nothing to read: one line, exit 2
    empty = subprocess.run([sys.executable, str(tool), '--out-root', str(tmp_path / 'none'), '--output',
                            str(page)], capture_output=True, text=True, timeout=120)
    assert empty.returncode == 2 and 'results: error: no commute output under' in empty.stderr
