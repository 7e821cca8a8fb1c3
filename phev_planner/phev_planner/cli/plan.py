"""plan: compute discharge plans for a scenario (route model from its training trips),
save each as an MCAP plan bag, and print a summary (cost, fuel, final SoC, solve time,
plan size: the storage argument of Sec. 6)."""

import argparse
import sys
import time
from pathlib import Path

from phev_core.errors import InputError
from phev_core.quasi_static import fit_quasi_static_model
from phev_core.scenario import check_soc_window, load_scenario
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_planner.methods import compute_plan, parse_methods
from phev_planner.scenario_route import fit_scenario_route
from phev_core.arguments import positive_float, whole_number


def build_parser():
    parser = argparse.ArgumentParser(prog='plan', description=__doc__.split('\n\n')[0].replace('\n', ' '))
    parser.add_argument('--scenario', required=True, help='scenario YAML')
    parser.add_argument('--methods', default='detailed,simplified,dp',
                        help='comma-separated, of: detailed, simplified, dp, dp_expected (the DP over the '
                             'training trips\' demands) (default %(default)s)')
    parser.add_argument('--out', required=True, help='output directory (one plan bag per method)')
    parser.add_argument('--force', action='store_true', help='replace existing plan bags')
    parser.add_argument('--vehicle', help="vehicle YAML (default: phev_core's Table 1 vehicle)")
    parser.add_argument('--segment-m', type=positive_float, default=100.0,
                        help='route segment length (default %(default)s m)')
    parser.add_argument('--soc-points', type=whole_number(2), default=400,
                        help='DP SoC grid points M (default %(default)s)')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        methods = parse_methods(args.methods)
    except InputError as error:
        print(f"plan: error: {error}", file=sys.stderr)
        return 2
    log = (lambda text: None) if args.quiet else (lambda text: print(f"  {text}", flush=True))
    try:
        out = Path(args.out)
        targets = {method: out / method for method in methods}
        existing = [str(path) for path in targets.values() if path.exists()]
        if existing and not args.force:
            raise InputError(existing[0], 'output', existing[0], 'exists already; use --force to replace it')
        vehicle = load_vehicle(args.vehicle or default_vehicle_path())
        check_soc_window(load_scenario(args.scenario), vehicle, args.vehicle or '')
        model = fit_quasi_static_model(vehicle)
        scenario, fit = fit_scenario_route(args.scenario, args.segment_m, per_trip='dp_expected' in methods)
        log(f"route {scenario.route_id}: {fit.model.segments} segments, speed fit RMS {fit.speed_rms:.2f} m/s")
        rows = []
        for method in methods:
            plan = compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc, method,
                                soc_points=args.soc_points, log=log)
            plan.stamp_ns = time.time_ns()
            plan.save(targets[method], force=args.force)
            rows.append((method, plan))
    except InputError as error:
        print(f"plan: error: {error}", file=sys.stderr)
        return 2
    print(f"\nplans for {scenario.route_id} (SoC {scenario.initial_soc:.2f} -> {scenario.final_soc:.2f}) in {out}")
    print(f"{'method':<12}{'cost EUR':>10}{'fuel kg':>10}{'final SoC':>11}{'lambda0':>10}{'solve s':>9}"
          f"{'size bytes':>12}  status")
    for method, plan in rows:
        print(f"{method:<12}{plan.predicted_cost_eur:>10.4f}{plan.predicted_fuel_kg:>10.3f}"
              f"{plan.soc_reference[-1]:>11.3f}{plan.lambda0:>10.3f}{plan.solve_time_s:>9.2f}"
              f"{plan.size_bytes:>12d}  {plan.status}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
