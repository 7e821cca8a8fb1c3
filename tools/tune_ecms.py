"""Tune the PI gains of the SoC-reference and CDCS laws (the same gains for both, as the
paper does) on a scenario's training trips: grid search, closed loop in the plant
library, plans from the training trips themselves. ``--laws`` scores other laws the same
way (e.g. cost_to_go_pi, whose PI acts on the DP's own optimal trajectory).

Score per gain pair: energy cost (fuel + electricity used) summed over the training trips
and both laws, plus 50 EUR per unit SoC that a trip ends below x_f (a missed final SoC
is not a saving) and 20 EUR per unit of RMS deviation from the target (reference or x_f
below x_s), so that gains which track loosely or let the SoC sag are not preferred.

Usage: python tools/tune_ecms.py SCENARIO [--kp 60,150,300] [--ki 0.3,1,3] [--laws soc_reference,cdcs]
       [--vehicle YAML]
"""

import argparse
import itertools
import sys

import numpy as np

from phev_core.quasi_static import fit_quasi_static_model
from phev_core.scenario import load_scenario
from phev_core.trip_bag import read_trip_bag
from phev_core.vehicle import default_vehicle_path, load_vehicle
from phev_ecms.controller import EcmsController
from phev_ecms.ecms import ECMS
from phev_ecms.equivalence import LAWS, LawSettings
from phev_planner.methods import compute_plan
from phev_planner.route_fitting import fit_route
from phev_plant_sim.plant import PlantConfig, simulate_many


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('scenario')
    parser.add_argument('--kp', default='60,150,300')
    parser.add_argument('--ki', default='0.3,1,3')
    parser.add_argument('--laws', default='soc_reference,cdcs', help='laws scored together (default %(default)s)')
    parser.add_argument('--vehicle', default='', help="vehicle YAML (default: phev_core's Table 1 vehicle)")
    args = parser.parse_args()
    laws = [name.strip() for name in args.laws.split(',') if name.strip()]
    unknown = [name for name in laws if name not in LAWS]
    if unknown or not laws:
        parser.error(f"--laws: unknown {unknown}; use {sorted(LAWS)}")
    scenario = load_scenario(args.scenario)
    model = fit_quasi_static_model(load_vehicle(args.vehicle or default_vehicle_path()))
    trips = [read_trip_bag(bag) for bag in scenario.training]
    route = fit_route(trips, scenario.route_id).model
    plans = {name: compute_plan(model, route, scenario.initial_soc, scenario.final_soc,
                                (LAWS[name].plan_methods or ('detailed',))[0]) for name in laws}
    rows = []
    for kp, ki in itertools.product([float(x) for x in args.kp.split(',')], [float(x) for x in args.ki.split(',')]):
        score, details = 0.0, []
        settings = LawSettings(kp=kp, ki=ki, final_soc=scenario.final_soc)
        runs = [(name, trip, LAWS[name].from_plan(plans[name], settings)) for name in laws for trip in trips]
        results = simulate_many(model.vehicle, [trip for _, trip, _ in runs],
                                [EcmsController(ECMS(model), law) for _, _, law in runs],
                                PlantConfig(initial_soc=scenario.initial_soc), trace_every=100)
        for (name, trip, law), result in zip(runs, results):
            soc, z = np.array(result.trace['soc']), np.array(result.trace['position_m'])
            if law.follows_reference:
                target = np.array([law.reference_at(p) for p in z])
                deviation = np.sqrt(np.mean((soc - target) ** 2))
            else:
                sustaining = soc <= scenario.final_soc + 0.025
                deviation = np.sqrt(np.mean((soc[sustaining] - scenario.final_soc) ** 2)) if sustaining.any() else 0
            shortfall = max(0.0, scenario.final_soc - result.final_soc)
            score += result.cost_eur + 50.0 * shortfall + 20.0 * deviation
            details.append(f"{name[:4]} {trip.name} cost {result.cost_eur:.3f} end {result.final_soc:.3f} "
                           f"dev {deviation:.4f}")
        rows.append((score, kp, ki))
        print(f"kp {kp:6.1f} ki {ki:5.2f}: score {score:.4f}  | " + '; '.join(details), flush=True)
    best = min(rows)
    print(f"\nbest: kp = {best[1]}, ki = {best[2]} (score {best[0]:.4f})")
    return 0


if __name__ == '__main__':
    sys.exit(main())
