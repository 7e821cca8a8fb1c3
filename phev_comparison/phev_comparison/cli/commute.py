"""commute: the strategy comparison of the paper's Sec. 5 on one scenario.

Plans from the scenario's training trips (detailed, simplified, DP), then every
validation trip driven with every strategy (SoC reference from the detailed and from the
simplified plan, DP cost-to-go, CDCS), one MCAP run bag per run; then the report, read
from the bags.

Two engines give the same bags (tests/test_engines.py): ``--engine library`` (default)
runs the plant and the ECMS in the compiled closed loop and writes the bag directly;
``--engine ros`` runs the planner, ECMS and plant nodes in lockstep over real topics with
the recorder (the deployment path, 400-800x slower)."""

import argparse
import math
import signal
import sys
import time
from pathlib import Path

from phev_comparison.report import report, write_manifest
from phev_comparison.planning import plan_scenario
from phev_comparison.ros_engine import run_all
from phev_comparison.run_spec import RunSpec
from phev_comparison.strategies import DISTURBANCE_STRATEGIES, RUN_STRATEGIES, TABLE3_STRATEGIES
from phev_comparison.yardsticks import Yardsticks
from phev_core.cache import Cache, default_cache_dir
from phev_core.errors import InputError, WriteError, load_yaml_mapping
from phev_core.output import ReplacedOutput, check_free_space
from phev_core.processes import TerminatedAsInterrupt
from phev_core.scenario import check_soc_window, load_scenario
from phev_core.arguments import non_negative_float, positive_int, real_number, whole_number


def build_parser():
    parser = argparse.ArgumentParser(prog='commute', description=__doc__.split('\n\n')[0].replace('\n', ' '))
    parser.add_argument('--scenario', required=True, help='scenario YAML')
    parser.add_argument('--out', required=True, help='output directory (plans/, runs/, report.md, figures)')
    parser.add_argument('--force', action='store_true', help='replace an existing output directory')
    parser.add_argument('--vehicle', default='', help="vehicle YAML (default: phev_core's Table 1 vehicle)")
    parser.add_argument('--strategies', help=f"comma-separated of {', '.join(RUN_STRATEGIES)} (default: the four of "
                                             "Table 3; with a disturbance: soc_ref_detailed, soc_ref_replan, "
                                             "cost_to_go)")
    parser.add_argument('--disturbance', metavar='POSITION_M:DURATION_S[:AUX_W]',
                        help="the traffic-jam experiment (Sec. 6): stand still for DURATION_S at the slowest point "
                             "within 300 m of POSITION_M with AUX_W of extra auxiliary load (default 0); also from the "
                             "scenario's 'disturbance' key")
    parser.add_argument('--trips', type=non_negative_int, default=0, help='only the first N validation trips (0 = all)')
    parser.add_argument('--max-duration', type=non_negative_seconds, default=0.0,
                        help='drive only the first seconds of each trip (0 = whole trips)')
    parser.add_argument('--engine', choices=('library', 'ros'), default='library',
                        help="library: the compiled closed loop writing the run bags (default); ros: the nodes in "
                             "lockstep with the recorder (same bags, minutes instead of seconds)")
    parser.add_argument('--jobs', type=positive_int, default=2, help='runs at a time (default %(default)s: both cores)')
    parser.add_argument('--no-bound', dest='bound', action='store_false',
                        help='skip the hindsight bound (the DP on each validation trip as driven, 1 s stages)')
    parser.add_argument('--cache', metavar='DIR', default=None,
                        help="where plans, calibrations, bounds and oracles are kept for reuse: a result is reused "
                             "only where its trips (by content), vehicle, scenario numbers, settings and code are all "
                             "the same (default: $PHEV_CACHE_DIR, else ~/.cache/phev; delete it to clear it)")
    parser.add_argument('--no-cache', dest='use_cache', action='store_false',
                        help='compute everything afresh and keep nothing for reuse')
    parser.add_argument('--kp', type=non_negative_float,
                        help='PI gain of the SoC-reference and CDCS laws (default: config/commute.yaml)')
    parser.add_argument('--ki', type=non_negative_float,
                        help='PI integral gain, same laws (default: config/commute.yaml)')
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    log = lambda text: print(text, flush=True)
    try:
        disturbance = parse_disturbance(args.disturbance) if args.disturbance else None
        default = DISTURBANCE_STRATEGIES if disturbance or scenario_disturbance(args.scenario) else \
            TABLE3_STRATEGIES
        strategies = [s.strip() for s in (args.strategies or ','.join(default)).split(',') if s.strip()]
        unknown = [s for s in strategies if s not in RUN_STRATEGIES]
        if unknown or not strategies:
            raise InputError('--strategies', 'strategies', args.strategies,
                             f"unknown {unknown}; use {list(RUN_STRATEGIES)}")
        out = Path(args.out)
        # every input read and checked before anything is replaced
        from phev_core.vehicle import default_vehicle_path, load_vehicle

        check_soc_window(load_scenario(args.scenario), load_vehicle(args.vehicle or default_vehicle_path()),
                         args.vehicle)
        replaced = ReplacedOutput(out, args.force, 'folder', 'phev_bringup commute', beside=True)
        with TerminatedAsInterrupt() as stop, replaced:
            return _compare(args, out, strategies, disturbance, log, replaced, stop)
    except InputError as error:
        print(f"commute: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:            # before anything was written
        print("commute: interrupted", file=sys.stderr)
        return 130


def run_bags_bytes(trips, strategies, max_duration_s):
    """About what the run bags of ``trips`` x ``strategies`` take, with the plans' and
    yardsticks' files (a few MB)."""
    from phev_comparison.library_engine import run_bag_bytes
    from phev_core.trip_bag import read_trip_bag

    durations = [read_trip_bag(trip).duration_s for trip in trips]
    if max_duration_s > 0:
        durations = [min(d, max_duration_s) for d in durations]
    return sum(run_bag_bytes(d) for d in durations) * len(strategies) + 10_000_000


def _compare(args, out, strategies, disturbance, log, replaced, stop):
    """Plans, runs and the report for ``out``, written into ``replaced.target`` (a fresh,
    marked folder: ``out`` itself, or beside an earlier output that it replaces once
    complete); Ctrl-C or SIGTERM (``stop``) ends it with the workers stopped and the bags
    closed."""
    started = time.monotonic()
    work = replaced.target
    disturbance = disturbance or scenario_disturbance(args.scenario)
    scenario = load_scenario(args.scenario)
    trips = scenario.validation[:args.trips] if args.trips else scenario.validation
    check_free_space(out, run_bags_bytes(trips, strategies, args.max_duration),
                     f"{len(trips) * len(strategies)} run bags")
    cache = Cache((Path(args.cache) if args.cache else default_cache_dir()) if args.use_cache else None, log)
    if cache.enabled:
        log(f"cache: {cache.root} (--no-cache to compute everything afresh)")
    # the yardsticks go first, in worker processes beside the plans and the library runs
    yardsticks = Yardsticks(scenario, trips, work, log, vehicle=args.vehicle, max_duration_s=args.max_duration,
                            jobs=args.jobs, cache=cache) if args.bound and not disturbance else None
    try:
        from phev_ecms.equivalence import LAWS

        # the plans the strategies follow (CDCS: the detailed plan's x_f only), each
        # calibrated in closed loop on the training trips when a strategy follows it calibrated
        methods = {RUN_STRATEGIES[s].plan_method for s in strategies}
        calibrate = {RUN_STRATEGIES[s].plan_key for s in strategies if LAWS[RUN_STRATEGIES[s].law].needs_calibration}
        scenario, plans = plan_scenario(args.scenario, work, log, vehicle=args.vehicle, calibrate=calibrate,
                                        jobs=args.jobs, methods=methods, cache=cache)
        if disturbance:
            log(f"disturbance: {disturbance[1]:.0f} s standstill near {disturbance[0]:.0f} m, "
                f"{disturbance[2]:.0f} W extra aux load")
        names = run_trip_names(trips)
        specs = [RunSpec(name=f"{names[trip]}_{strategy}", strategy=strategy, trip_bag=str(trip),
                         plan_bag=str(plans[RUN_STRATEGIES[strategy].plan_key]),
                         out_dir=str(work / 'runs' / f"{names[trip]}_{strategy}"),
                         initial_soc=scenario.initial_soc, max_duration_s=args.max_duration, kp=args.kp, ki=args.ki,
                         disturbance=disturbance, final_soc=scenario.final_soc, vehicle=args.vehicle)
                 for trip in trips for strategy in strategies]
        write_manifest(work, scenario.route_id, specs, scenario.synthetic)
        if yardsticks and args.engine == 'ros':
            yardsticks.wait()                   # the nodes' runs get the cores to themselves
        log(f"{len(specs)} runs ({len(trips)} validation trips x {len(strategies)} strategies), {args.jobs} at a "
            f"time, {args.engine} engine")
        if args.engine == 'library':
            from phev_comparison import library_engine

            outcome = library_engine.run_all(specs, jobs=args.jobs, log=log)
        else:
            outcome = run_all(specs, jobs=args.jobs, log=log)
        try:
            text, runs, table = report(work, scenario=scenario.route_id,
                                       yardsticks_ready=yardsticks and yardsticks.wait)
        except WriteError as error:       # the runs are done and kept: the report can be written later
            print(f"commute: error: {error}; the run bags are kept in {out / 'runs'}: `report {out}` writes the "
                  f"report once there is space", file=sys.stderr)
            return 1
    except BaseException as error:
        if yardsticks:
            yardsticks.cancel()
        if not (isinstance(error, KeyboardInterrupt) or stop.requested):
            raise
        where = replaced.interrupted()   # beside an earlier output: that one stays as it was
        old = replaced.keep_old()
        kept = (f"; the output it replaces is kept in {old}" if old else
                f"; {out} is as it was before this run" if where != replaced.path else '')
        how = 'interrupted' if stop.signum == signal.SIGINT else f'stopped by {signal.Signals(stop.signum).name}'
        print(f"commute: {how}; the bags in {where / 'runs'} are closed where the runs stopped "
              f"(`report {where}` shows what ran){kept}", file=sys.stderr)
        return stop.exit_code
    print('\n' + text)
    for run in runs:
        if run.strategy == 'cdcs' and run.complete and run.final_soc > scenario.final_soc + 0.025 + 0.005:
            print(f"\nnote: {run.trip} ends at SoC {run.final_soc:.3f} under CDCS, above x_s: the trip is within the "
                  f"electric range and the comparison is moot for it")
    failed = [name for name, error in outcome.items() if error]
    if cache.summary():
        print(f"\n{cache.summary()}")
    print(f"\nreport: {out / 'report.md'}, {out / 'report.csv'}, figures in {out}; "
          f"{len(specs) - len(failed)} of {len(specs)} runs complete in {time.monotonic() - started:.0f} s")
    return 1 if failed else 0


def run_trip_names(trips):
    """A unique name per validation trip: its folder name, with as many parent folders as
    it takes where trips share one (runs of same-named trips must not share a bag)."""
    parts = {trip: Path(trip).parts for trip in trips}
    depth = {trip: 1 for trip in trips}
    while True:
        names = {trip: '_'.join(parts[trip][-depth[trip]:]) for trip in trips}
        clashes = [t for t in trips if list(names.values()).count(names[t]) > 1 and depth[t] < len(parts[t])]
        if not clashes:
            break
        for trip in clashes:
            depth[trip] += 1
    if len(set(names.values())) < len(names):
        raise InputError('scenario', 'validation', [str(t) for t in trips], 'the same trip is listed twice')
    return names


non_negative_int = whole_number(0, note=' (0 = all)')
non_negative_seconds = real_number(least=0.0, unit='seconds', note=' (0 = whole trips)')


def parse_disturbance(text, source='--disturbance'):
    parts = str(text).split(':')
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    # isfinite first: NaN passes a `< 0` test, since every comparison with it is False
    if len(values) not in (2, 3) or not all(math.isfinite(v) and v >= 0 for v in values) or values[1] == 0:
        raise InputError(source, 'disturbance', text, 'expected POSITION_M:DURATION_S[:AUX_W], finite non-negative '
                         'numbers, a duration above 0')
    return (values[0], values[1], values[2] if len(values) == 3 else 0.0)


def scenario_disturbance(path):
    """The scenario's optional 'disturbance' key: {position_m, duration_s, aux_power_w}."""
    try:
        data = load_yaml_mapping(path, 'scenario keys')
    except InputError:
        return None                       # load_scenario reports the file's problem
    entry = data.get('disturbance')
    if entry is None:
        return None
    if not isinstance(entry, dict) or 'position_m' not in entry or 'duration_s' not in entry:
        raise InputError(path, 'disturbance', entry, 'expected a mapping with position_m, duration_s (aux_power_w)')
    return parse_disturbance(f"{entry['position_m']}:{entry['duration_s']}:{entry.get('aux_power_w', 0)}", str(path))


if __name__ == '__main__':
    sys.exit(main())
