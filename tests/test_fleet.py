"""The fleet commands end to end on a local Ray with 2 CPUs, through their executables:
4 SYNTHETIC commuters, one of them made infeasible (a final SoC above the SoC window),
plans (idempotent rerun, failure recorded with its reason, index against the plan bags),
evaluation with the library plant and the report."""

import importlib.util
import math
import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from phev_core.plan import load_plan
from phev_core.scenario import load_scenario
from phev_core.trip_bag import read_trip_bag

pytest.importorskip('ray')
pytest.importorskip('pyarrow')

from conftest import ros_domain  # noqa: E402
from phev_core.processes import die_with_parent  # noqa: E402
from phev_fleet import store  # noqa: E402

# end to end: the executables as separate processes (`make test-fast` leaves them out)
pytestmark = pytest.mark.end_to_end


def fleet_command(name, *args, timeout=600):
    from ament_index_python.packages import get_package_prefix

    executable = Path(get_package_prefix('phev_fleet')) / 'lib' / 'phev_fleet' / name
    env = {**os.environ, 'RAY_AUTH_MODE': 'disabled'}
    ray_args = [] if name == 'fleet_report' else ['--cpus', '2']
    result = subprocess.run([str(executable), *args, *ray_args], capture_output=True, text=True, timeout=timeout,
                            env=env)
    assert result.returncode == 0, result.stderr[-3000:]
    assert 'Traceback' not in result.stdout
    return result.stdout


# Its four commuters: 1.8 km urban, 11.5 km motorway, 8.6 km rural and 6.4 km urban (made
# infeasible below): each route type in 28 km of commutes. Plans are calibrated in closed loop
# on every training trip, so the trips' driving time is what the fleet tests cost; from x0 0.4
# the motorway commute burns fuel (the report has a saving to give) where from the default
# 0.85 only a commute of 30 km and more would.
FLEET_SEED = 392
FLEET_INITIAL_SOC = 0.4


def coarse_calibration(fleet):
    """The calibration settings file the fleet's plans are made with (fleet_plan --calibration):
    the package's, on a coarse grid of three price scales without refinement. These tests
    are of the fleet's commands; the calibration itself is tested in test_calibration."""
    return fleet.parent / 'coarse_calibration.yaml'


def plan_args(fleet):
    """fleet_plan's arguments for the test fleet: the fleet and its coarse calibration."""
    return ['--fleet', str(fleet), '--calibration', str(coarse_calibration(fleet))]


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    from ament_index_python.packages import get_package_share_directory

    folder = tmp_path_factory.mktemp('fleet') / 'fleet4'
    settings = yaml.safe_load((Path(get_package_share_directory('phev_comparison')) / 'config' /
                               'calibration.yaml').read_text())
    settings['calibration'].update(price_scales=[0.8, 1.0, 1.2], refine_steps=[])
    coarse_calibration(folder).write_text(yaml.safe_dump(settings))
    out = fleet_command('fleet_synth', '--commuters', '4', '--seed', str(FLEET_SEED), '--initial-soc',
                        str(FLEET_INITIAL_SOC), '--out', str(folder))
    assert '4 of 4 commuters' in out and 'SYNTHETIC' in out
    return folder


def test_synthetic_commuters_are_labelled_and_complete(fleet):
    manifest = store.read_table(fleet / store.MANIFEST)
    assert [row['commuter_id'] for row in manifest] == ['c000000', 'c000001', 'c000002', 'c000003']
    assert all(row['synthetic'] and row['status'] == 'ok' for row in manifest)
    for row in manifest:
        scenario = load_scenario(fleet / row['scenario'])
        assert len(scenario.training) == 5 and len(scenario.validation) == 5
        trip = read_trip_bag(scenario.validation[0])
        # the route's one-way distance: the trips drive it (within the speed integration's error)
        assert trip.length_m == pytest.approx(row['distance_km'] * 1000.0, rel=0.03)
        metadata = yaml.safe_load((scenario.validation[0] / 'metadata.yaml').read_text())
        assert metadata['rosbag2_bagfile_information']['custom_data']['synthetic'] == 'true'
        assert 1.0 * 1.609 <= row['distance_km'] <= 50 * 1.609          # the distribution's range
    assert (fleet / 'commuters' / 's0000').is_dir()                    # sharded, not one flat folder


def test_plans_are_idempotent_record_failures_and_match_the_index(fleet):
    infeasible = load_scenario(fleet / 'commuters' / 's0000' / 'c000003' / 'scenario.yaml').path
    text = infeasible.read_text()
    infeasible.write_text(text.replace(f'initial_soc: {FLEET_INITIAL_SOC}', 'initial_soc: 0.97')
                          .replace('final_soc: 0.3', 'final_soc: 0.96'))
    out = fleet_command('fleet_plan', *plan_args(fleet))
    index = store.read_table(fleet / store.PLAN_INDEX)
    assert len(index) == 8
    failed = [row for row in index if row['status'] != 'ok']
    assert {row['commuter_id'] for row in failed} == {'c000003'} and len(failed) == 2
    assert all(row['reason'] for row in failed) and 'c000003' in out
    for row in index:
        if row['status'] == 'ok':
            plan = load_plan(fleet / row['path'])
            assert plan.predicted_cost_eur == pytest.approx(row['predicted_cost_eur'], rel=1e-12)
            assert plan.route_id == row['commuter_id'] and plan.method == row['method']
            assert row['size_bytes'] == sum(f.stat().st_size for f in (fleet / row['path']).iterdir())
    stamps = {row['path']: (fleet / row['path'] / 'metadata.yaml').stat().st_mtime_ns
              for row in index if row['status'] == 'ok'}
    again = fleet_command('fleet_plan', *plan_args(fleet))
    assert '6 of 8 plans ok (6 already there), 2 failed' in again
    assert {path: (fleet / path / 'metadata.yaml').stat().st_mtime_ns for path in stamps} == stamps   # not rewritten
    # one method asked for: the index keeps the other method's plans (fleet_eval drives them)
    one = fleet_command('fleet_plan', *plan_args(fleet), '--methods', 'dp')
    assert '3 of 4 plans ok (3 already there), 1 failed' in one and '(and 4 of other methods, kept)' in one
    after = store.read_table(fleet / store.PLAN_INDEX)
    assert sorted((r['commuter_id'], r['method'], r['status'], r['path']) for r in after) == \
        sorted((r['commuter_id'], r['method'], r['status'], r['path']) for r in index)


def task_workers(ancestor):
    """PIDs of Ray workers running a task now (their process title is 'ray::task') below
    process ``ancestor``: the local Ray instance a fleet command started, not any other Ray
    job on the machine (a second suite, a user's fleet run)."""
    pids = []
    for pid in descendants(ancestor):
        try:
            if Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')[0].startswith(b'ray::task'):
                pids.append(pid)
        except OSError:
            pass
    return pids


def test_a_killed_worker_s_task_is_retried(fleet):
    if not (fleet / store.PLAN_INDEX).exists():
        pytest.skip('needs the plans of the test above')
    for method in ('detailed', 'dp'):
        shutil.rmtree(store.plan_dir(fleet, 'c000000', method))
    from ament_index_python.packages import get_package_prefix

    executable = Path(get_package_prefix('phev_fleet')) / 'lib' / 'phev_fleet' / 'fleet_plan'
    process = subprocess.Popen([str(executable), *plan_args(fleet), '--cpus', '2'], text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               env={**os.environ, 'RAY_AUTH_MODE': 'disabled'})
    # kill a worker that has been in one task for 0.3 s: one of c000000's two plans (a second
    # or more), not a 50 ms skip of an existing plan, so that task can only finish by a retry
    killed, first_seen = None, {}
    deadline = time.monotonic() + 120
    while killed is None and process.poll() is None and time.monotonic() < deadline:
        now = time.monotonic()
        workers = task_workers(process.pid)
        first_seen = {pid: first_seen.get(pid, now) for pid in workers}
        for pid, since in first_seen.items():
            if now - since >= 0.3:
                os.kill(pid, signal.SIGKILL)
                killed = pid
                break
        time.sleep(0.02)
    out, err = process.communicate(timeout=300)
    assert killed is not None, 'no long task seen'
    assert process.returncode == 0, err[-3000:]
    index = store.read_table(fleet / store.PLAN_INDEX)
    assert sum(row['status'] == 'ok' for row in index) == 6          # the killed task ran again
    assert all((fleet / row['path'] / 'metadata.yaml').exists() for row in index if row['status'] == 'ok')


def descendants(pid):
    """PIDs of the processes below ``pid`` (from /proc: Ray's raylet, GCS and workers)."""
    children = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                parent = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(parent, []).append(int(entry.name))
    found, queue = [], [pid]
    while queue:
        for child in children.get(queue.pop(), []):
            found.append(child)
            queue.append(child)
    return found


def test_planner_node_serves_the_fleet_s_plan_store(fleet, tmp_path):
    """planner_node as its executable with fleet:=DIR: the latched topic carries the started
    commuter's stored plan; the service returns two other commuters' plans, one stored and
    one missing (computed, stored, and then the same bag on disk), and names a bad id."""
    if not (fleet / store.PLAN_INDEX).exists():
        pytest.skip('needs the plans of the test above')
    import rclpy
    from ament_index_python.packages import get_package_prefix
    from phev_core import topics
    from phev_core.plan import plan_from_msg
    from phev_msgs.msg import DischargePlan
    from phev_msgs.srv import ComputePlan

    index = {(row['commuter_id'], row['method']): row for row in store.read_table(fleet / store.PLAN_INDEX)}
    missing = store.plan_dir(fleet, 'c000002', 'dp')
    shutil.rmtree(missing)
    domain = ros_domain()
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    executable = Path(get_package_prefix('phev_planner')) / 'lib' / 'phev_planner' / 'planner_node'
    log = tmp_path / 'planner_node.log'
    server = subprocess.Popen([str(executable), '--ros-args', '-p', f'fleet:={fleet}', '-p', 'route_id:=c000001',
                               '-p', 'method:=detailed'], env=env, text=True, stdout=subprocess.DEVNULL,
                              stderr=log.open('w'), preexec_fn=die_with_parent)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        from rclpy.executors import SingleThreadedExecutor

        node = rclpy.create_node('fleet_client', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        published = []
        node.create_subscription(DischargePlan, topics.PLAN.name, published.append, topics.PLAN.qos_profile())
        client = node.create_client(ComputePlan, topics.COMPUTE_PLAN_SERVICE)
        assert client.wait_for_service(timeout_sec=60.0), log.read_text()[-3000:]

        def call(route_id, method, soc=0.0, final_soc=0.0):
            request = ComputePlan.Request(route_id=route_id, method=method, position_m=0.0, soc=soc,
                                          final_soc=final_soc)
            # as a client would: a response can be lost while the server's writer is still
            # matching this client's reader (seen once in a full-suite run), so ask again
            for _ in range(3):
                future = client.call_async(request)
                executor.spin_until_future_complete(future, timeout_sec=40.0)
                if future.done():
                    return future.result()
                client.remove_pending_request(future)
            pytest.fail(f"no answer to {route_id} {method} in 3 tries; the server's log:\n{log.read_text()[-3000:]}")

        stored = call('c000000', DischargePlan.METHOD_CONVEX_DETAILED)
        assert stored.success and stored.message.startswith('stored detailed plan of c000000'), stored.message
        plan = plan_from_msg(stored.plan)
        assert plan.route_id == 'c000000' and plan.method == 'detailed'
        assert plan.predicted_cost_eur == pytest.approx(index['c000000', 'detailed']['predicted_cost_eur'], rel=1e-12)

        computed = call('c000002', DischargePlan.METHOD_DYNAMIC_PROGRAMMING, soc=FLEET_INITIAL_SOC,
                        final_soc=0.30)   # the scenario window
        assert computed.success and computed.message.startswith('computed and stored dp plan'), computed.message
        plan = plan_from_msg(computed.plan)
        on_disk = load_plan(missing)
        assert plan.route_id == on_disk.route_id == 'c000002' and plan.method == 'dp'
        assert plan.predicted_cost_eur == pytest.approx(on_disk.predicted_cost_eur, rel=1e-12)
        assert plan.predicted_cost_eur == pytest.approx(index['c000002', 'dp']['predicted_cost_eur'], rel=1e-6)
        assert (plan.cost_to_go == on_disk.cost_to_go).all()

        unknown = call('c000099', DischargePlan.METHOD_DYNAMIC_PROGRAMMING)
        assert not unknown.success
        assert "route_id = 'c000099'" in unknown.message and 'no such commuter' in unknown.message
        infeasible = call('c000003', DischargePlan.METHOD_DYNAMIC_PROGRAMMING)
        assert not infeasible.success and infeasible.message

        deadline = time.monotonic() + 10.0
        while not published and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert published, 'no plan on the latched topic'
        latched = plan_from_msg(published[-1])       # the started commuter's, not the ones served since
        assert latched.route_id == 'c000001' and latched.method == 'detailed'
        assert latched.predicted_cost_eur == pytest.approx(index['c000001', 'detailed']['predicted_cost_eur'],
                                                           rel=1e-12)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
        server.send_signal(signal.SIGINT)
        server.communicate(timeout=10)
    err = log.read_text()
    assert server.returncode == 0 and 'Traceback' not in err, err[-2000:]


def test_evaluation_and_report(fleet):
    if not (fleet / store.PLAN_INDEX).exists():
        pytest.skip('needs the plans of the test above')
    out = fleet_command('fleet_eval', '--fleet', str(fleet), '--trips', '1', '--no-bound')
    assert '3 of 4 commuters evaluated' in out and 'without a usable plan' in out
    runs = store.read_table(fleet / 'results' / 'runs.parquet')
    assert {row['strategy'] for row in runs} == {'cdcs', 'soc_ref_detailed', 'cost_to_go_pi', 'soc_ref_detailed_cal',
                                                 'cost_to_go_cal', 'constant_lambda_oracle'}
    oracles = [row for row in runs if row['strategy'] == 'constant_lambda_oracle']
    assert len(oracles) == 3 and all(-30.0 <= row['lambda_star'] <= 0.0 for row in oracles)
    assert all(row['final_soc'] >= 0.30 - 0.002 for row in oracles)          # lands on x_f, or above it
    assert {row['commuter_id'] for row in runs} == {'c000000', 'c000001', 'c000002'}
    for row in runs:     # the charge correction: fuel + (x_f - x_end) x the plan's kg per unit SoC
        assert (row['fuel_at_xf_kg'] - row['fuel_kg']) * (0.30 - row['final_soc']) >= 0.0
    report = fleet_command('fleet_report', '--fleet', str(fleet))
    assert 'SYNTHETIC' in report and '## By distance band' in report and 'c000003' in report
    for figure in ('fig_fleet_savings_hist.png', 'fig_fleet_savings_cdf.png'):
        assert (fleet / figure).stat().st_size > 5000
    # the results page's fleet table carries the fleet report's medians (fuel change = -saving)
    spec = importlib.util.spec_from_file_location('results_tool', Path(__file__).resolve().parents[1] / 'tools' /
                                                  'results.py')
    results_tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(results_tool)
    table = '\n'.join(results_tool.fleet_lines(fleet))
    assert table.startswith('## The fleet') and '| CDCS |' not in table
    medians = re.findall(r'^- ([^:\n]+): median ([+-][0-9.]+) %, helps', report, re.M)
    assert medians, report                  # a commuter that burns fuel has a saving per strategy
    for label, median in medians:
        row = next(line for line in table.splitlines() if line.startswith(f'| {label} |'))
        assert row.split(' | ')[2] == f"{-float(median):+.1f} %", (label, median, row)
    shutil.rmtree(fleet / 'results')


def test_the_preview_controller_s_plan_and_its_strategy(fleet):
    """fleet_plan --methods detailed_preview: each commuter's detailed plan calibrated for the
    ECMS with a preview, indexed under its own key beside the plans kept; fleet_eval then
    drives the preview strategy with it."""
    if not (fleet / store.PLAN_INDEX).exists():
        pytest.skip('needs the plans of the tests above')
    out = fleet_command('fleet_plan', *plan_args(fleet), '--methods', 'detailed_preview')
    assert '3 of 4 plans ok (0 already there), 1 failed' in out and '(and 8 of other methods, kept)' in out
    index = {(row['commuter_id'], row['method']): row for row in store.read_table(fleet / store.PLAN_INDEX)}
    for commuter in ('c000000', 'c000001', 'c000002'):
        preview, paper = (load_plan(fleet / index[commuter, key]['path']) for key in ('detailed_preview', 'detailed'))
        assert preview.method == paper.method == 'detailed' and preview.calibration.trips == 5
        assert preview.lambda0 == pytest.approx(paper.lambda0, rel=1e-9)     # the same plan, its own calibration
    out = fleet_command('fleet_eval', '--fleet', str(fleet), '--trips', '1', '--no-bound')
    runs = store.read_table(fleet / 'results' / 'runs.parquet')
    assert {row['commuter_id'] for row in runs if row['strategy'] == 'soc_ref_detailed_preview'} == \
        {'c000000', 'c000001', 'c000002'}
    shutil.rmtree(fleet / 'results')


def test_unknown_plan_methods_are_named_in_one_line(tmp_path):
    from ament_index_python.packages import get_package_prefix

    for package, name, args in (('phev_fleet', 'fleet_plan', ['--fleet', str(tmp_path)]),
                                ('phev_planner', 'plan', ['--scenario', 'x.yaml', '--out', str(tmp_path / 'p')])):
        executable = Path(get_package_prefix(package)) / 'lib' / package / name
        result = subprocess.run([str(executable), *args, '--methods', 'detailed,convexx'], capture_output=True,
                                text=True, timeout=120)
        assert result.returncode == 2 and 'Traceback' not in result.stderr
        assert f"{name}: error: --methods: methods = 'detailed,convexx': unknown ['convexx']" in result.stderr


def test_a_rerun_into_another_fleet_or_a_cut_table_is_refused_in_one_line(fleet, tmp_path):
    """fleet_synth with another seed into an existing fleet would describe one fleet over the
    trip bags of another; a truncated manifest or an empty plan index is named, never a
    pyarrow traceback. Nothing is touched."""
    from ament_index_python.packages import get_package_prefix

    def failing(name, *args):
        executable = Path(get_package_prefix('phev_fleet')) / 'lib' / 'phev_fleet' / name
        result = subprocess.run([str(executable), *args], capture_output=True, text=True, timeout=120,
                                env={**os.environ, 'RAY_AUTH_MODE': 'disabled'})
        assert result.returncode == 2 and 'Traceback' not in result.stderr, result.stderr[-3000:]
        assert len(result.stderr.strip().splitlines()) == 1, result.stderr
        return result.stderr

    manifest = (fleet / store.MANIFEST).read_bytes()
    error = failing('fleet_synth', '--commuters', '4', '--seed', '99', '--out', str(fleet))
    assert (f"{fleet / store.MANIFEST}: seed = {FLEET_SEED}: the fleet in {fleet} was made with another seed than "
            f"--seed 99" in error)
    error = failing('fleet_synth', '--commuters', '4', '--seed', str(FLEET_SEED), '--initial-soc',
                    str(FLEET_INITIAL_SOC), '--final-soc', '0.25', '--out', str(fleet))
    assert f"initial_soc, final_soc = ({FLEET_INITIAL_SOC}, 0.3): the fleet" in error and '--final-soc 0.25' in error
    assert (fleet / store.MANIFEST).read_bytes() == manifest
    missing = tmp_path / 'no_such_calibration.yaml'
    error = failing('fleet_plan', '--fleet', str(fleet), '--calibration', str(missing))
    assert f"{missing}: file = '{missing}': cannot be read" in error
    bad = tmp_path / 'bad_calibration.yaml'
    bad.write_text('calibration:\n  price_scales: [1.0, fast]\n')
    error = failing('fleet_plan', '--fleet', str(fleet), '--calibration', str(bad))
    assert f"{bad}: calibration = " in error and 'expected numbers' in error
    cut = tmp_path / 'cut'
    (cut / 'plans').mkdir(parents=True)
    (cut / store.MANIFEST).write_bytes(manifest[:len(manifest) // 2])
    error = failing('fleet_eval', '--fleet', str(cut))
    assert f"{cut / store.MANIFEST}: file" in error and 'is not a readable Parquet table' in error
    (cut / store.MANIFEST).write_bytes(manifest)
    (cut / store.PLAN_INDEX).write_bytes(b'')
    error = failing('fleet_eval', '--fleet', str(cut))
    assert f"{cut / store.PLAN_INDEX}: file" in error and 'is not a readable Parquet table' in error


def test_fleet_synth_refuses_a_commuter_count_beyond_its_ids_at_once(tmp_path):
    from ament_index_python.packages import get_package_prefix

    executable = Path(get_package_prefix('phev_fleet')) / 'lib' / 'phev_fleet' / 'fleet_synth'
    for count, limit in (('100000000000', 'at most 1000000'), ('0', 'at least 1')):
        result = subprocess.run([str(executable), '--commuters', count, '--out', str(tmp_path / 'f')],
                                capture_output=True, text=True, timeout=120)
        assert result.returncode == 2 and 'Traceback' not in result.stderr
        assert f"fleet_synth: error: argument --commuters: {count}: {limit} (commuter ids c000000..c999999)" \
            in result.stderr
        assert not (tmp_path / 'f').exists()          # refused before any work


def test_planner_node_names_a_bad_commuter_in_one_line(fleet):
    from ament_index_python.packages import get_package_prefix

    executable = Path(get_package_prefix('phev_planner')) / 'lib' / 'phev_planner' / 'planner_node'
    for route_id, expected in (('c000077', f"route_id = 'c000077': no such commuter in the fleet {fleet}"),
                               ('x12', "route_id = 'x12': expected a commuter id like 'c000123'")):
        result = subprocess.run([str(executable), '--ros-args', '-p', f'fleet:={fleet}', '-p', f'route_id:={route_id}'],
                                capture_output=True, text=True, timeout=120)
        assert result.returncode != 0 and 'Traceback' not in result.stderr
        assert expected in result.stderr.strip().splitlines()[-1]


def test_the_strategy_summary_counts_only_commuters_that_burn_fuel():
    """By hand: savings 5, 3, 6, -1 % and one electric commuter (NaN): 4 commuters, median
    4.0 %, 3 of 4 helped (75 %), median 40 g per trip, shares of the bound's saving 50, 30,
    60, -10 % (median 40) and of the oracle's 100, 60, 120, -20 % (median 80); the electric
    commuter's share (900 %, the noise of a charge correction) is not counted."""
    from phev_fleet.cli.fleet_report import electric_commuters, strategy_summary

    values = ((5.0, 50.0, 50.0, 100.0), (3.0, 30.0, 30.0, 60.0), (6.0, 60.0, 60.0, 120.0), (-1.0, -10.0, -10.0, -20.0),
              (math.nan, 2.0, 900.0, 900.0))
    rows = [dict(commuter_id=f'c{k}', strategy='soc_ref_detailed_cal', saving_vs_cdcs_pct=saving,
                 saving_g_per_trip=grams, share_of_bound_pct=bound, share_of_oracle_pct=oracle, trips_used=1)
            for k, (saving, grams, bound, oracle) in enumerate(values)]
    rows += [dict(commuter_id='c4', strategy='cdcs', saving_vs_cdcs_pct=math.nan, saving_g_per_trip=math.nan,
                  share_of_bound_pct=math.nan, share_of_oracle_pct=math.nan, trips_used=1)]
    summary = strategy_summary(rows, ['soc_ref_detailed_cal'])['soc_ref_detailed_cal']
    assert summary == dict(commuters=4, median_saving=4.0, helped=75.0, grams_per_trip=40.0, bound_share=40.0,
                           oracle_share=80.0)
    assert electric_commuters(rows) == ['c4']


def test_the_fleet_target_line_takes_the_strategy_with_the_best_median_and_gives_verdicts():
    """By hand: SoC-ref calibrated saves 5, 3, 6, -1 % (median 4.0, helps 3 of 4 = 75 %), the DP
    calibrated 2, 3, 4 % (median 3.0, helps all); commuters with no percentage (electric) are
    not counted; the oracle is not a precomputed strategy."""
    from phev_fleet.cli.fleet_report import target_line

    rows = ([{'strategy': 'soc_ref_detailed_cal', 'saving_vs_cdcs_pct': v} for v in (5.0, 3.0, 6.0, -1.0, math.nan)]
            + [{'strategy': 'cost_to_go_cal', 'saving_vs_cdcs_pct': v} for v in (2.0, 3.0, 4.0)]
            + [{'strategy': 'constant_lambda_oracle', 'saving_vs_cdcs_pct': 9.0}])
    line = target_line(rows)
    assert 'SoC-ref detailed, calibrated, median +4.0 % (met), helps 75 % of 4 (missed by 5.0 points)' in line
    assert target_line(rows, median_target=4.5).count('median +4.0 % (missed by 0.5 points)') == 1
    assert target_line([{'strategy': 'cdcs', 'saving_vs_cdcs_pct': math.nan}]) is None


def test_sigterm_stops_a_fleet_command_as_ctrl_c_does_and_leaves_no_ray_process(fleet):
    """SIGTERM while a plan task runs: one line, exit 143, no stack dump of Ray's own SIGTERM
    handler, Ray shut down (no process of its left) and the plan index as it was (last in
    this file: the plan it stops is not made again)."""
    if not (fleet / store.PLAN_INDEX).exists():
        pytest.skip('needs the plans of the tests above')
    index = store.read_table(fleet / store.PLAN_INDEX)
    shutil.rmtree(store.plan_dir(fleet, 'c000001', 'detailed'))
    from ament_index_python.packages import get_package_prefix

    executable = Path(get_package_prefix('phev_fleet')) / 'lib' / 'phev_fleet' / 'fleet_plan'
    process = subprocess.Popen([str(executable), *plan_args(fleet), '--cpus', '2'], text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               env={**os.environ, 'RAY_AUTH_MODE': 'disabled'})
    deadline, below = time.monotonic() + 120, []
    while process.poll() is None and time.monotonic() < deadline and not task_workers(process.pid):
        time.sleep(0.05)
    below = descendants(process.pid)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=120)
    assert below, 'no Ray process seen'
    assert process.returncode == 143 and err.strip().endswith('fleet_plan: interrupted'), err[-2000:]
    assert 'SIGTERM received' not in err and 'Traceback' not in err, err[-2000:]
    time.sleep(2.0)
    assert not [pid for pid in below if Path(f'/proc/{pid}').exists()], 'Ray processes left'
    assert store.read_table(fleet / store.PLAN_INDEX) == index
