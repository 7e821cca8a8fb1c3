"""Tune the calibrated laws' gain and landing distance (config/calibration.yaml) on the
training trips of the shipped routes, with the calibration's own honest objective.

For every (kp, landing_min_m) of the grid, every route and every plan method, the plan is
calibrated on its scenario's training trips (phev_comparison.calibration: the best price
scale by mean fuel at x_f plus the landing penalty); the score of a grid point is the sum
over routes and methods of that objective divided by CDCS's mean fuel at x_f on the same
trips (so that every route weighs the same). Nothing rewards tracking; validation trips
are never driven. Prints every grid point's score and per-route figures, then the best.

``--held-out``: the score is taken on trips the plan was not fitted to, as validation trips
are: for each route with two or more training trips, each training trip in turn is left
out, the route model, the plans and their calibration come from the others, and the
left-out trip is driven with the calibrated law (its objective over CDCS's fuel at x_f on
it, summed over folds and methods). The in-sample score cannot see the landing: a plan
fitted to a trip predicts that trip's regeneration and its demand, and every training trip
lands within the band at every grid point.

The grid's kp is the calibration's first gain: a plan whose training trips it does not land
is searched again at kp times config/calibration.yaml's kp_factors, as in every calibration
(``--kp-factors ''`` turns that off, as it was before 2026-12-21).

The oracle trajectory a plan's reference is blended with (phev_comparison.calibration) comes
from the trips the plan is fitted to: held out, from the fold's fitted trips only.

``--controller preview``: the plans of the strategies driven by that ECMS variant
(phev_comparison.strategies.CONTROLLERS; soc_ref_detailed_preview's detailed plan), calibrated
for it and driven with it; the best kp and blend go to config/calibration.yaml's controllers.

Usage: python tools/tune_landing.py [--routes hilly_cd,...] [--kp 2.5,5,10] [--landing-min 500,1000,2000]
       [--blend 0,0.5,1] [--kp-factors 2,4] [--jobs 2] [--held-out] [--controller preview]
"""

import argparse
import itertools
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from phev_comparison.calibration import (CALIBRATED_LAW, LANDING_BAND, CalibrationSettings, calibrate_plan,
                                      oracle_trajectory, score_runs)
from phev_comparison.library_engine import drive, vehicle_model
from phev_comparison.run_spec import ecms_variant_settings
from phev_comparison.strategies import CONTROLLERS, RUN_STRATEGIES
from phev_core.charge_balance import kg_per_unit_soc
from phev_core.trip_bag import read_trip_bag
from phev_ecms.equivalence import LAWS, LawSettings
from phev_plant_sim.plant import PlantConfig
from phev_planner.methods import PLANNER_METHODS, compute_plan
from phev_planner.route_fitting import fit_route
from phev_planner.scenario_route import fit_scenario_route

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = 'hilly_cd,expressway_ab,expressway_ba,hilly_dc,gothenburg_commute'


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--routes', default=SHIPPED, help='bags/<route>/scenario.yaml of each (default %(default)s)')
    parser.add_argument('--kp', default='2.5,5,10')
    parser.add_argument('--landing-min', default='500,1000,2000', help='landing_min_m values')
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--blend', default=None,
                        help="comma-separated reference_blend values (default: config/calibration.yaml's)")
    parser.add_argument('--kp-factors', default=None,
                        help="comma-separated factors of the stiffer gains tried (default: config/calibration.yaml's; "
                             "'' none)")
    parser.add_argument('--held-out', action='store_true',
                        help='score each training trip left out of the fit (routes with >= 2 training trips)')
    parser.add_argument('--controller', default='', choices=sorted(CONTROLLERS),
                        help="the ECMS variant the plans are calibrated for and driven with (default: the paper's)")
    args = parser.parse_args()
    args.methods = PLANNER_METHODS if not args.controller else sorted(
        {s.plan_method for s in RUN_STRATEGIES.values() if s.controller == args.controller})
    args.period, args.preview = ecms_variant_settings(args.controller)
    model = vehicle_model()
    base = CalibrationSettings.from_config(ROOT / 'phev_comparison' / 'config' / 'calibration.yaml')
    if args.kp_factors is not None:
        try:
            factors = tuple(float(x) for x in args.kp_factors.split(',') if x.strip())
        except ValueError:
            parser.error(f"--kp-factors {args.kp_factors!r}: expected comma-separated numbers > 1")
        if any(not f > 1.0 for f in factors):
            parser.error(f"--kp-factors {args.kp_factors!r}: expected comma-separated numbers > 1")
        base = replace(base, kp_factors=factors)
    if args.held_out:
        return search_grid(args, base, 'held-out score', held_out_folds(args, model))
    return search_grid(args, base, 'score', in_sample_cases(args, model))


def cdcs_fuel_at_target(model, plan, trips, scenario, config):
    """CDCS's mean fuel at x_f on ``trips`` (the score's denominator)."""
    law = lambda: LAWS['cdcs'].from_plan(plan, LawSettings(final_soc=scenario.final_soc))
    runs = [drive(model, trip, law(), config, record=False).result for trip in trips]
    return score_runs(runs, scenario.final_soc, kg_per_unit_soc(plan.lambda0)).fuel_at_target_kg


def in_sample_cases(args, model):
    """Per route, the plans of all its training trips, scored by their calibration's own
    objective on those trips: settings -> (score, details)."""
    cases = []
    for route in args.routes.split(','):
        scenario, fit = fit_scenario_route(ROOT / 'bags' / route / 'scenario.yaml')
        trips = [read_trip_bag(bag) for bag in scenario.training]
        plans = {m: compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc,
                                 m) for m in args.methods}
        config = PlantConfig(initial_soc=scenario.initial_soc)
        cdcs_fuel = cdcs_fuel_at_target(model, plans['detailed'], trips, scenario, config)
        print(f"{route}: {len(trips)} training trips, CDCS fuel at x_f {cdcs_fuel:.4f} kg", flush=True)
        oracle_runs = oracle_trajectory(model, fit.model, trips, scenario.initial_soc, scenario.final_soc, args.jobs)
        cases.append((route, scenario, trips, plans, cdcs_fuel, oracle_runs))

    def score_point(settings):
        score, details = 0.0, []
        for route, scenario, trips, plans, cdcs_fuel, oracle_runs in cases:
            for method, plan in plans.items():
                calibrated, trials = calibrate_plan(model, plan, trips, scenario.initial_soc, settings, jobs=args.jobs,
                                                    oracle_runs=oracle_runs, decision_period_s=args.period,
                                                    preview=args.preview)
                best = min(trials[1:], key=lambda t: t.objective_kg)
                score += best.objective_kg / cdcs_fuel
                details.append(f"{route}/{method} x{best.price_scale:.2f} "
                               f"{(best.fuel_at_target_kg / cdcs_fuel - 1) * 100:+.1f} % "
                               f"end {min(best.final_socs):.3f}..{max(best.final_socs):.3f}")
        return score, '', '', details
    return score_point


def held_out_folds(args, model):
    """Per route with two or more training trips, each left out in turn: the plans of the
    others, calibrated on them, driven on the one left out: settings -> (score, details)."""
    folds = []
    for route in args.routes.split(','):
        scenario, _ = fit_scenario_route(ROOT / 'bags' / route / 'scenario.yaml', per_trip=False)
        trips = [read_trip_bag(bag) for bag in scenario.training]
        if len(trips) < 2:
            print(f"{route}: {len(trips)} training trip, no fold", flush=True)
            continue
        config = PlantConfig(initial_soc=scenario.initial_soc)
        for left in range(len(trips)):
            fitted = [trip for q, trip in enumerate(trips) if q != left]
            fit = fit_route(fitted, scenario.route_id)
            plans = {m: compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc, m)
                     for m in args.methods}
            cdcs_fuel = cdcs_fuel_at_target(model, plans['detailed'], [trips[left]], scenario, config)
            # the fitted trips' oracle trajectory: the left-out trip's is never seen
            oracle_runs = oracle_trajectory(model, fit.model, fitted, scenario.initial_soc, scenario.final_soc,
                                            args.jobs)
            print(f"{route}: {trips[left].name} left out, CDCS fuel at x_f {cdcs_fuel:.4f} kg, "
                  f"{sum(oracle_runs.landed)} of {len(fitted)} fitted trips land at a constant lambda", flush=True)
            folds.append((route, scenario, fitted, trips[left], plans, cdcs_fuel, config, oracle_runs))

    def score_point(settings):
        score, misses, details, by_method = 0.0, 0, [], {}
        for route, scenario, fitted, left, plans, cdcs_fuel, config, oracle_runs in folds:
            for method, plan in plans.items():
                calibrated, _ = calibrate_plan(model, plan, fitted, scenario.initial_soc, settings, jobs=args.jobs,
                                               oracle_runs=oracle_runs, decision_period_s=args.period,
                                               preview=args.preview)
                law = LAWS[CALIBRATED_LAW[method]](calibrated, calibrated.calibration)
                run = score_runs([drive(model, left, law, config, args.period, record=False,
                                        preview=args.preview).result], plan.final_soc, kg_per_unit_soc(plan.lambda0))
                score += run.objective_kg / cdcs_fuel
                final = run.final_socs[0]
                misses += abs(final - plan.final_soc) > LANDING_BAND + 1e-9
                subtotal = by_method.setdefault(method, [0.0, 0])
                subtotal[0] += run.objective_kg / cdcs_fuel
                subtotal[1] += abs(final - plan.final_soc) > LANDING_BAND + 1e-9
                details.append(f"{route}/{left.name}/{method} x{calibrated.calibration.price_scale:.2f} "
                               f"{(run.fuel_at_target_kg / cdcs_fuel - 1) * 100:+.1f} % end {final:.3f}")
        methods = ', '.join(f"{method} {total:.4f} ({missed} out)" for method, (total, missed) in by_method.items())
        return (score, f", {misses} of {len(details)} runs outside x_f +- {LANDING_BAND} [{methods}]",
                f", {misses} misses", details)
    return score_point


def search_grid(args, base, label, score_point):
    """Every (kp, landing_min_m) of the grid scored by ``score_point(settings)`` -> (score,
    note on the point, note on the best, per-plan details); prints each and the best."""
    rows = []
    blends = [base.reference_blend] if args.blend is None else [float(x) for x in args.blend.split(',')]
    for kp, least, blend in itertools.product([float(x) for x in args.kp.split(',')],
                                              [float(x) for x in args.landing_min.split(',')], blends):
        started = time.monotonic()
        settings = replace(base, kp=kp, landing_min_m=least, reference_blend=blend)
        score, note, best_note, details = score_point(settings)
        rows.append((score, kp, least, blend, best_note))
        print(f"kp {kp:5.1f} landing_min_m {least:6.0f} reference_blend {blend:4.2f}: {label} {score:.4f}{note} "
              f"({time.monotonic() - started:.0f} s) | " + '; '.join(details), flush=True)
    best = min(rows)
    print(f"\nbest: kp = {best[1]}, landing_min_m = {best[2]}, reference_blend = {best[3]} ({label} {best[0]:.4f}"
          f"{best[4]}; {np.mean([r[0] for r in rows]):.4f} mean over the grid)")
    return 0


if __name__ == '__main__':
    sys.exit(main())
