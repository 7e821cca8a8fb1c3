"""Tune the calibrated laws' gain and landing distance (config/calibration.yaml) on the
training trips of the shipped routes, with the calibration's own honest objective.

For every (kp, landing_min_m) of the grid, every route and every plan method, the plan is
calibrated on its scenario's training trips (phev_bringup.calibration: the best price
scale by mean fuel at x_f plus the landing penalty); the score of a grid point is the sum
over routes and methods of that objective divided by CDCS's mean fuel at x_f on the same
trips (so that every route weighs the same). Nothing rewards tracking; validation trips
are never driven. Prints every grid point's score and per-route figures, then the best.

Usage: python tools/tune_landing.py [--routes hilly_cd,...] [--kp 2.5,5,10] [--landing-min 500,1000,2000]
       [--jobs 2]
"""

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

from phev_bringup.calibration import CalibrationSettings, calibrate_plan, score_runs
from phev_bringup.library_engine import drive, vehicle_model
from phev_core.charge_balance import kg_per_unit_soc
from phev_core.trip_bag import read_trip_bag
from phev_ecms.equivalence import LAWS, LawSettings
from phev_plant_sim.plant import PlantConfig
from phev_planner.methods import PLANNER_METHODS, compute_plan
from phev_planner.scenario_route import fit_scenario_route

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = 'hilly_cd,expressway_ab,expressway_ba,hilly_dc,gothenburg_commute'


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--routes', default=SHIPPED, help='bags/<route>/scenario.yaml of each (default %(default)s)')
    parser.add_argument('--kp', default='2.5,5,10')
    parser.add_argument('--landing-min', default='500,1000,2000', help='landing_min_m values')
    parser.add_argument('--jobs', type=int, default=2)
    args = parser.parse_args()
    model = vehicle_model()
    base = CalibrationSettings.from_config(ROOT / 'phev_bringup' / 'config' / 'calibration.yaml')
    cases = []
    for route in args.routes.split(','):
        scenario, fit = fit_scenario_route(ROOT / 'bags' / route / 'scenario.yaml')
        trips = [read_trip_bag(bag) for bag in scenario.training]
        plans = {m: compute_plan(model, fit.model, scenario.initial_soc, scenario.final_soc, m) for m in PLANNER_METHODS}
        config = PlantConfig(initial_soc=scenario.initial_soc)
        cdcs_law = lambda: LAWS['cdcs'].from_plan(plans['detailed'], LawSettings(final_soc=scenario.final_soc))
        cdcs = score_runs([drive(model, trip, cdcs_law(), config, record=False).result for trip in trips],
                          scenario.final_soc, kg_per_unit_soc(plans['detailed'].lambda0))
        print(f"{route}: {len(trips)} training trips, CDCS fuel at x_f {cdcs.fuel_at_target_kg:.4f} kg", flush=True)
        cases.append((route, scenario, trips, plans, cdcs.fuel_at_target_kg))
    rows = []
    for kp, least in itertools.product([float(x) for x in args.kp.split(',')],
                                       [float(x) for x in args.landing_min.split(',')]):
        started = time.monotonic()
        settings = CalibrationSettings(kp=kp, landing_min_m=least, price_scales=base.price_scales)
        score, details = 0.0, []
        for route, scenario, trips, plans, cdcs_fuel in cases:
            for method, plan in plans.items():
                calibrated, trials = calibrate_plan(model, plan, trips, scenario.initial_soc, settings, jobs=args.jobs)
                best = min(trials[1:], key=lambda t: t.objective_kg)
                score += best.objective_kg / cdcs_fuel
                details.append(f"{route}/{method} x{best.price_scale:.2f} {(best.fuel_at_target_kg / cdcs_fuel - 1) * 100:+.1f} % "
                               f"end {min(best.final_socs):.3f}..{max(best.final_socs):.3f}")
        rows.append((score, kp, least))
        print(f"kp {kp:5.1f} landing_min_m {least:6.0f}: score {score:.4f} ({time.monotonic() - started:.0f} s) | "
              + '; '.join(details), flush=True)
    best = min(rows)
    print(f"\nbest: kp = {best[1]}, landing_min_m = {best[2]} (score {best[0]:.4f}; "
          f"{np.mean([r[0] for r in rows]):.4f} mean over the grid)")
    return 0


if __name__ == '__main__':
    sys.exit(main())
