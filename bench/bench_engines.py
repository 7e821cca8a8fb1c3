"""Engine benchmarks: the library and ROS engines of the comparison.

1. Library engine: one run of the comparison (SoC-ref detailed on a whole synthetic
   commute trip) including the run bag, as a multiple of real time (budget >= 5000x per
   run), 3 runs, median and spread. Baseline in the same run: the ROS engine (planner,
   ECMS, plant nodes in lockstep with the recorder, one process) on the first 300 s of
   the same trip.
2. The main job: `commute` of the default scenario (bags/gothenburg_commute, bounds and
   oracles included, the report) on this built tree, wall time, once with --quick, else 3
   times: as `make run` does it (the default strategies, their plans calibrated on the
   training trips), first with an empty cache of its own (budget < 45 s), then again with
   that cache (nothing changed: budget < 15 s); as the baseline, the paper's five
   strategies alone with an empty cache (no calibration: what the engines' budget was
   first set for). The user's cache (~/.cache/phev) is never read.

Usage: python bench/bench_engines.py [--quick]   (workspace sourced)
"""

import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from table import bench_main  # noqa: E402

SCENARIO = ROOT / 'bags' / 'gothenburg_commute' / 'scenario.yaml'
TRIP = ROOT / 'bags' / 'gothenburg_commute' / 'synthetic_00'


def engine_speeds(root, repeats, ros_seconds):
    from phev_comparison.library_engine import run_library, vehicle_model
    from phev_comparison.planning import plan_scenario
    from phev_comparison.ros_engine import run_one
    from phev_comparison.run_spec import RunSpec, shared_parameters

    scenario, plans = plan_scenario(SCENARIO, root, log=lambda text: None, calibrate=False)
    spec = lambda name, seconds=0.0: RunSpec(name=name, strategy='soc_ref_detailed', trip_bag=str(TRIP),
                                             plan_bag=str(plans['detailed']), out_dir=str(root / name),
                                             initial_soc=scenario.initial_soc, max_duration_s=seconds,
                                             final_soc=scenario.final_soc)
    vehicle_model()
    shared = shared_parameters()
    run_library(spec('warm-up', 60.0), shared)              # the compiled kernels loaded
    speeds = []
    for i in range(repeats):
        result, wall = run_library(spec(f'library_{i}'), shared)
        speeds.append(result.duration_s / wall)
    ros, ros_wall = run_one(spec('ros', ros_seconds))
    size = sum(f.stat().st_size for f in (root / 'library_0').iterdir()) / 1e6
    return speeds, result.duration_s, size, ros.duration_s / ros_wall


def commute_once(out, cache, *extra):
    started = time.monotonic()
    result = subprocess.run([sys.executable, str(ROOT / 'tools' / 'ros2run.py'), 'phev_bringup', 'commute',
                             '--scenario', str(SCENARIO), '--out', str(out), '--cache', str(cache), *extra],
                            capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"commute failed: {result.stderr[-2000:]}")
    return time.monotonic() - started


def commute_times(repeats, *extra, warm=False):
    """Wall times of ``repeats`` commutes, each with an empty cache of its own, and (``warm``)
    of a second commute with that cache."""
    cold, again = [], []
    for _ in range(repeats):
        folder = Path(tempfile.mkdtemp(prefix='bench_commute_'))
        try:
            cold.append(commute_once(folder / 'out', folder / 'cache', *extra))
            if warm:
                again.append(commute_once(folder / 'out_again', folder / 'cache', *extra))
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    return cold, again


def collect(quick=False):
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        speeds, duration, size, ros = engine_speeds(Path(folder), 3, 60.0 if quick else 300.0)
    rows.append((f'library engine, one run with its bag ({duration:.0f} s trip, {size:.0f} MB bag), 3 runs',
                 f'{statistics.median(speeds):.0f}x real time ({min(speeds):.0f}..{max(speeds):.0f}x)', '>= 5000x',
                 f'ROS engine (nodes + recorder, lockstep): {ros:.0f}x'))
    from phev_comparison.strategies import TABLE3_STRATEGIES

    cold, warm = commute_times(1 if quick else 3, warm=True)
    paper, _ = commute_times(1 if quick else 3, '--strategies', 'soc_ref_detailed,soc_ref_simplified,cost_to_go,'
                                                                'cost_to_go_pi,cdcs')
    figure = lambda values: f'{statistics.median(values):.0f} s ({min(values):.0f}..{max(values):.0f} s)'
    runs = f'{len(cold)} run{"s" if len(cold) > 1 else ""}'
    rows.append((f'make run, first: commute of the default scenario, {len(TABLE3_STRATEGIES)} strategies, an empty '
                 f'cache ({runs})', figure(cold), '< 45 s',
                 f'the paper\'s 5 strategies, no calibration: {figure(paper)}'))
    rows.append((f'make run, again: the same commute with the first one\'s cache ({runs})', figure(warm), '< 15 s',
                 f'the first run: {figure(cold)}'))
    return rows


def main():
    return bench_main(__doc__, collect)


if __name__ == '__main__':
    sys.exit(main())
