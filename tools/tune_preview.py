"""Sweep the preview ECMS's horizon, settle time and acceleration persistence
(soc_ref_detailed_preview's controller, phev_ecms.ecms_core.PreviewSettings) on the training
trips of the shipped routes.

For every (horizon, settle, persist) of the grid and every route, the detailed plan is calibrated for
that ECMS on the route's training trips (phev_comparison.calibration.calibrate_plan, the
calibration's own objective: mean fuel at x_f plus the landing penalty) and the best
candidate's objective, fuel at x_f, price scale, gain and final SoCs are printed, then the
grid ranked by the objective summed over routes with each route's change against the
current setting (phev_comparison.strategies.CONTROLLERS['preview']). Validation trips are never
driven. In sample: the route model is fitted to the same trips, so its predicted speed is
better than on a new trip (a held-out check is still to be made before a default moves).

Usage: python tools/tune_preview.py [--routes gothenburg_commute,hilly_cd,...] [--horizons 15,30,60]
       [--settles 5,10,20,40] [--persists 0] [--jobs 2]
"""

import argparse
import sys
import time
from dataclasses import replace

ROUTES = ('gothenburg_commute', 'hilly_cd', 'hilly_dc', 'expressway_ab', 'expressway_ba')


def numbers(text):
    try:
        values = [float(part) for part in text.split(',') if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected numbers separated by commas") from None
    if not values or any(not value >= 0.0 for value in values):
        raise argparse.ArgumentTypeError(f"{text!r}: expected non-negative numbers")
    return values


def build_parser():
    parser = argparse.ArgumentParser(prog='tune_preview', description=__doc__.split('\n\n')[0].replace('\n', ' '))
    parser.add_argument('--routes', default=','.join(ROUTES), help='shipped routes (bags/<route>/scenario.yaml)')
    parser.add_argument('--horizons', type=numbers, default=[15.0, 30.0, 60.0], help='preview horizons, s')
    parser.add_argument('--settles', type=numbers, default=[5.0, 10.0, 20.0, 40.0], help='settle times, s')
    parser.add_argument('--persists', type=numbers, default=[0.0], help="how long the car's acceleration is "
                        "predicted to go on, s")
    parser.add_argument('--jobs', type=int, default=2, help='trips driven at a time (default %(default)s)')
    return parser


def main(argv=None):
    from phev_comparison.calibration import (CalibrationSettings, calibrate_plan, oracle_trajectory,
                                             uses_oracle_trajectory)
    from phev_comparison.run_spec import ecms_variant_settings
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_planner.methods import compute_plan
    from phev_planner.scenario_route import fit_scenario_route

    args = build_parser().parse_args(argv)
    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    settings = CalibrationSettings.from_config()
    period, current = ecms_variant_settings('preview')
    grid = [(h, s, p) for h in args.horizons for s in args.settles for p in args.persists]
    if (current.horizon_s, current.settle_s, current.persist_s) not in grid:
        grid.append((current.horizon_s, current.settle_s, current.persist_s))
    scores = {point: {} for point in grid}
    for route in args.routes.split(','):
        scenario, fit = fit_scenario_route(f'bags/{route}/scenario.yaml', per_trip=False)
        training = [read_trip_bag(bag) for bag in scenario.training]
        plan = compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc, 'detailed')
        oracle_runs = None
        if uses_oracle_trajectory('detailed', settings.reference_blend):
            oracle_runs = oracle_trajectory(model, fit.model, training, scenario.initial_soc, scenario.final_soc,
                                            args.jobs)
        for horizon, settle, persist in grid:
            started = time.monotonic()
            preview = replace(current, horizon_s=horizon, settle_s=settle, persist_s=persist)
            _, trials = calibrate_plan(model, plan, training, scenario.initial_soc, settings, jobs=args.jobs,
                                       decision_period_s=period, oracle_runs=oracle_runs, preview=preview)
            best = min(trials[1:], key=lambda t: t.objective_kg)      # trials[0]: the paper's law
            scores[(horizon, settle, persist)][route] = best.objective_kg
            print(f"{route} horizon {horizon:g} s, settle {settle:g} s, persist {persist:g} s: objective "
                  f"{best.objective_kg:.4f} kg, fuel at x_f {best.fuel_at_target_kg:.4f} kg, price scale "
                  f"{best.price_scale:.3f}, kp {best.kp:g}, final SoC "
                  f"{', '.join(f'{x:.3f}' for x in best.final_socs)} ({time.monotonic() - started:.0f} s)",
                  flush=True)
    base = scores[(current.horizon_s, current.settle_s, current.persist_s)]
    print(f"\nranked by the objective summed over the routes (change per route against the current "
          f"{current.horizon_s:g} s / {current.settle_s:g} s / {current.persist_s:g} s):")
    for point, by_route in sorted(scores.items(), key=lambda item: sum(item[1].values())):
        print(f"  horizon {point[0]:g} s, settle {point[1]:g} s, persist {point[2]:g} s: "
              f"{sum(by_route.values()):.4f} kg; "
              + ', '.join(f"{route} {(by_route[route] / base[route] - 1) * 100:+.1f} %" for route in by_route))
    return 0


if __name__ == '__main__':
    sys.exit(main())
