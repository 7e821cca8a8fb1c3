"""Experiment of the plans issue (not part of commute): the DP plan's cost-to-go as the
expected cost over the training trips' own demands (the paper's Sec. 6; phev_planner.dp
``scenario_inputs``: each training trip fitted alone by Eq. 18 on the route's segments, the
controller seeing a segment's demand before it chooses) instead of the cost on the mean
route. The plan is calibrated on the training trips as commute calibrates the DP plan,
then driven on the validation trips with the calibrated DP law and scored against the
CDCS, oracle and calibrated-DP rows of a commute output of the same scenario.

Usage (the workspace sourced):
    python tools/expected_dp.py SCENARIO COMMUTE_OUT_DIR
"""

import argparse
import csv
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np


def trip_routes(fit):
    """Each training trip fitted alone (Eq. 18, the route's segments and altitude)."""
    from phev_core.route_model import RouteModel
    from phev_planner.route_model import fit_pwl

    model = fit.model
    per_segment = int(round((len(fit.grid_m) - 1) / model.segments))
    routes = []
    for q in range(len(fit.speed_samples)):
        speed, _ = fit_pwl(fit.grid_m, per_segment, model.segments, fit.speed_samples[q:q + 1], 0.03)
        routes.append(RouteModel(model.route_id, model.boundaries_m, np.maximum(speed, 0.0), model.boundary_altitude,
                                 model.stop_speed))
    return routes


def expected_dp_plan(model, fit, plan_dp, initial_soc, final_soc, soc_points=400):
    """``plan_dp`` (the DP plan on the mean route) with the expected cost-to-go, its
    trajectory on the mean route and its lambda0."""
    from phev_planner.dp import DPProblem
    from phev_planner.segments import segment_inputs

    scenarios = [segment_inputs(route, model, tolerance=np.inf) for route in trip_routes(fit)]
    solution = DPProblem(model, fit.model, initial_soc, final_soc, soc_points=soc_points,
                         scenario_inputs=scenarios).solve()
    lambda0 = float(np.interp(initial_soc, solution.soc_grid, np.gradient(solution.cost_to_go[0].astype(float),
                                                                          solution.soc_grid.astype(float))))
    return replace(plan_dp, soc_reference=solution.soc, cost_to_go=solution.cost_to_go, lambda0=lambda0,
                   calibration=None, solve_time_s=solution.solve_time_s)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='expected_dp', description=__doc__.split('\n\n')[0].replace('\n', ' '))
    parser.add_argument('scenario', help='scenario YAML')
    parser.add_argument('out', help='a commute output of that scenario (plans/, report.csv)')
    args = parser.parse_args(argv)
    from phev_bringup.calibration import CalibrationSettings, calibrate_plan
    from phev_bringup.library_engine import drive
    from phev_core.charge_balance import fuel_at_target, kg_per_unit_soc
    from phev_core.plan import load_plan
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_ecms.equivalence import LAWS
    from phev_plant_sim.plant import PlantConfig
    from phev_planner.scenario_route import fit_scenario_route

    out = Path(args.out)
    if not (out / 'report.csv').is_file():
        print(f"expected_dp: error: {out / 'report.csv'}: no commute output there", file=sys.stderr)
        return 2
    scenario, fit = fit_scenario_route(args.scenario)
    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    training = [read_trip_bag(bag) for bag in scenario.training]
    shipped = load_plan(out / 'plans' / 'dp', (0.0, 1.0))
    plan = expected_dp_plan(model, fit, shipped, scenario.initial_soc, scenario.final_soc)
    print(f"{scenario.route_id}: expected DP over {len(training)} training trips in {plan.solve_time_s:.1f} s, "
          f"lambda0 {plan.lambda0:.3f} (mean route {shipped.lambda0:.3f})")
    calibrated, _ = calibrate_plan(model, plan, training, scenario.initial_soc, CalibrationSettings.from_config())
    c = calibrated.calibration
    print(f"  calibrated: price scale {c.price_scale:.3f}, training fuel at x_f {c.fuel_after_kg:.4f} kg "
          f"(the mean-route DP's: {shipped.calibration.fuel_after_kg:.4f} kg)")
    factor = kg_per_unit_soc(load_plan(out / 'plans' / 'detailed', (0.0, 1.0)).lambda0)   # as the report's
    rows = {}
    for row in csv.DictReader((out / 'report.csv').open()):
        rows.setdefault(row['trip'], {})[row['strategy']] = row
    config = PlantConfig(initial_soc=scenario.initial_soc)
    totals = {'expected': [0.0, 0.0], 'mean route': [0.0, 0.0]}
    for bag in scenario.validation:
        trip = read_trip_bag(bag)
        result = drive(model, trip, LAWS['cost_to_go_calibrated'](calibrated, c), config, record=False).result
        runs = rows[trip.name]
        cdcs, oracle = (float(runs[s]['fuel_corrected_kg']) for s in ('cdcs', 'constant_lambda_oracle'))
        cells = []
        for key, fuel, soc in (('expected', fuel_at_target(result.fuel_kg, result.final_soc, scenario.final_soc,
                                                          factor), result.final_soc),
                               ('mean route', float(runs['cost_to_go_cal']['fuel_corrected_kg']),
                                float(runs['cost_to_go_cal']['final_soc']))):
            totals[key][0] += cdcs - fuel
            totals[key][1] += cdcs - oracle
            cells.append(f"{key} {(fuel / cdcs - 1) * 100:+.1f} % ({(cdcs - fuel) / (cdcs - oracle) * 100:.0f} % of "
                         f"the oracle's saving, final SoC {soc:.3f})")
        print(f"  {trip.name}: " + '; '.join(cells))
    print('  route share of the oracle saving: ' + ', '.join(f"{k} {t[0] / t[1] * 100:.0f} %" for k, t in totals.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
