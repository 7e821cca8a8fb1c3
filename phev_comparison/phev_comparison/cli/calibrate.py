"""calibrate: calibrate plan bags in closed loop on their scenario's training trips (the
price of charge the calibrated laws use, phev_comparison.calibration), and print the
calibration with the training trips' fuel at x_f and final SoC before and after.

`plan` (phev_planner) computes the paper's plans; the calibration needs the plant and the
ECMS, a layer above the planner, so it is this command (and `commute`, which runs it on
every plan it makes). Each plan is rewritten in place (or into --out) with its calibration;
the paper's laws still follow it unchanged. The grid and scores go beside each plan as
<plan>_calibration.csv."""

import argparse
import sys
from pathlib import Path

from phev_core.errors import InputError
from phev_core.arguments import positive_int


def build_parser():
    parser = argparse.ArgumentParser(prog='calibrate', description=__doc__.split('\n\n')[0].replace('\n', ' '))
    parser.add_argument('--scenario', required=True, help='scenario YAML (its training trips are driven)')
    parser.add_argument('plans', nargs='+', help='plan bags (as written by plan or commute)')
    parser.add_argument('--out', help='folder for the calibrated plans (default: replace each plan in place)')
    parser.add_argument('--vehicle', default='', help="vehicle YAML (default: phev_core's Table 1 vehicle)")
    parser.add_argument('--config', help='calibration settings YAML (default: phev_comparison config/calibration.yaml)')
    parser.add_argument('--jobs', type=positive_int, default=2, help='trips driven at a time (default %(default)s)')
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return _calibrate(args)
    except InputError as error:
        print(f"calibrate: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('calibrate: interrupted; the plans not yet calibrated are unchanged', file=sys.stderr)
        return 130


def _calibrate(args):
    from phev_comparison.calibration import (CalibrationSettings, calibrate_plan, calibration_line,
                                             oracle_trajectory_line, oracle_trajectory, uses_oracle_trajectory,
                                             write_calibration_scores)
    from phev_comparison.library_engine import vehicle_model
    from phev_core.plan import load_plan
    from phev_core.scenario import load_scenario
    from phev_core.trip_bag import read_trip_bag

    if args.jobs < 1:
        raise InputError('--jobs', 'jobs', args.jobs, 'at least 1')
    scenario = load_scenario(args.scenario)
    settings = CalibrationSettings.from_config(args.config)
    model = vehicle_model(args.vehicle)
    vehicle = model.vehicle
    plans = [(Path(path), load_plan(path, (vehicle.soc_min, vehicle.soc_max))) for path in args.plans]
    for path, plan in plans:
        if plan.route_id != scenario.route_id:
            raise InputError(path, 'route_id', plan.route_id, f"the scenario is of route {scenario.route_id!r}")
    trips = [read_trip_bag(bag) for bag in scenario.training]
    print(f"calibrate: {len(plans)} plans on {len(trips)} training trips of {scenario.route_id} "
          f"(kp {settings.kp:g}, landing from {settings.landing_min_m:.0f} m, price scales "
          f"{', '.join(f'{x:g}' for x in settings.price_scales)})", flush=True)
    oracle_runs = {}            # by route boundaries: the plans of one `plan` run share their route
    for path, plan in plans:
        key = tuple(plan.route.boundaries_m)
        if uses_oracle_trajectory(plan.method, settings.reference_blend) and key not in oracle_runs:
            oracle_runs[key] = oracle_trajectory(model, plan.route, trips, scenario.initial_soc, plan.final_soc,
                                                 args.jobs)
            print(f"  {oracle_trajectory_line(oracle_runs[key], settings.reference_blend)}", flush=True)
        calibrated, trials = calibrate_plan(model, plan, trips, scenario.initial_soc, settings, jobs=args.jobs,
                                            log=lambda text: print(text, flush=True), oracle_runs=oracle_runs.get(key))
        target = Path(args.out) / path.name if args.out else path
        saved = calibrated.save(target, force=True)
        write_calibration_scores(target.parent / f"{target.name}_calibration.csv", trials)
        print(f"  {calibration_line(calibrated)} -> {saved}", flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
