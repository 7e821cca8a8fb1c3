"""The preview ECMS's settings (phev_ecms.ecms_core.PreviewSettings) tried on trips its
route model was not fitted to, at the constant lambda* of each trip (phev_ecms.oracle,
bisected to land on x_f): the held-out check of what tools/tune_preview.py scores in sample.

``--trips heldout`` (the default, to choose with): each training trip of a route driven
with the route model fitted to the route's other training trips (leave one out: in sample
the route model has seen the trip, and its speed prediction is better than on a new one).
``--trips validation``: the validation trips with the scenario's route model (to report,
never to choose). Per trip and setting: fuel at x_f (charge-balanced with the vehicle's
charge-sustaining lambda), final SoC, and the share of the hindsight bound's saving over
CDCS; then the share summed per route and over all routes.

Usage: python tools/preview_heldout.py [--routes hilly_dc,...] [--trips heldout|validation]
       [--settings current horizon_s=15 horizon_s=60,settle_s=20 ...]
('current': soc_ref_detailed_preview's ECMS; otherwise PreviewSettings fields changed from it.)
Run on a built tree (source install/setup.bash).
"""

import argparse
import sys
from dataclasses import fields, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the shipped routes with two or more training trips (one out, the others fit the route)
ROUTES = ('hilly_dc', 'hilly_cd', 'expressway_ab', 'gothenburg_commute')


def setting(text):
    """'current' or 'field=value,field=value' (PreviewSettings fields) -> {field: value}."""
    if text == 'current':
        return {}
    changes = {}
    for part in text.split(','):
        name, _, value = part.partition('=')
        try:
            number = float(value)
        except ValueError:
            number = float('nan')
        if not name or not number >= 0.0:
            raise argparse.ArgumentTypeError(f"{part!r}: expected field=value, the value a number >= 0")
        changes[name] = number
    return changes


def main(argv=None):
    parser = argparse.ArgumentParser(prog='preview_heldout', description=__doc__.split('\n\n')[0].replace('\n', ' '))
    parser.add_argument('--routes', default=','.join(ROUTES), help='shipped routes (bags/<route>/scenario.yaml)')
    parser.add_argument('--trips', choices=('heldout', 'validation'), default='heldout')
    parser.add_argument('--settings', nargs='+', type=setting, default=[{}, {'horizon_s': 15.0}, {'horizon_s': 60.0}],
                        help="settings to try: 'current' or field=value[,field=value] (default: current "
                             "horizon_s=15 horizon_s=60)")
    args = parser.parse_args(argv)
    try:
        from phev_ecms.ecms_core import PreviewSettings
    except ImportError:
        parser.error("phev_ecms is not importable: run on a built tree (source install/setup.bash)")
    known = {f.name for f in fields(PreviewSettings)}
    for changes in args.settings:
        for name in set(changes) - known:
            parser.error(f"--settings {name}={changes[name]:g}: {name!r} is not a PreviewSettings field "
                         f"({', '.join(sorted(known))})")
    from phev_comparison.library_engine import drive
    from phev_comparison.run_spec import ecms_variant_settings
    from phev_comparison.yardsticks import plant_bound
    from phev_core.charge_balance import kg_per_unit_soc
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.scenario import load_scenario
    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_ecms.equivalence import CDCSLaw, LawSettings
    from phev_ecms.oracle import constant_lambda_oracle
    from phev_plant_sim.plant import PlantConfig
    from phev_planner.route_fitting import fit_route

    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    kg = kg_per_unit_soc(LawSettings().lambda0)
    period, current = ecms_variant_settings('preview')
    names = [','.join(f'{k}={v:g}' for k, v in s.items()) or 'current' for s in args.settings]
    tried = [replace(current, **s) for s in args.settings]
    print(f"current: {current} (decision period {period:g} s)", flush=True)
    totals = {name: [0.0, 0.0] for name in names}
    for route in args.routes.split(','):
        scenario = load_scenario(ROOT / 'bags' / route / 'scenario.yaml')
        xf = scenario.final_soc
        config = PlantConfig(initial_soc=scenario.initial_soc)
        training = [read_trip_bag(bag) for bag in scenario.training]
        driven = training if args.trips == 'heldout' else [read_trip_bag(bag) for bag in scenario.validation]
        route_sums = {name: [0.0, 0.0] for name in names}
        print(f"== {route}", flush=True)
        for trip in driven:
            fitted_on = [t for t in training if t.name != trip.name]
            route_model = fit_route(fitted_on, scenario.route_id, per_trip=False).model
            at_xf = lambda result: result.fuel_kg + (xf - result.final_soc) * kg
            settings = LawSettings(final_soc=xf)
            cdcs = at_xf(drive(model, trip, CDCSLaw(xf, settings.lambda0, settings.kp, settings.ki), config,
                               record=False).result)
            try:
                bound = at_xf(plant_bound(model, trip, scenario.initial_soc, xf, config))
            except ValueError as error:
                print(f"{trip.name}: no bound ({error}), left out", flush=True)
                continue
            line = f"{trip.name}: CDCS {cdcs:.4f} kg, bound {bound:.4f} kg"
            for name, preview in zip(names, tried):
                oracle = constant_lambda_oracle(
                    lambda law: drive(model, trip, law, config, decision_period_s=period, record=False,
                                      preview=preview).result, xf, trip.name, route=route_model)
                fuel = at_xf(oracle)
                for sums in (route_sums[name], totals[name]):
                    sums[0] += cdcs - fuel
                    sums[1] += cdcs - bound
                line += (f" | {name}: {fuel:.4f} kg, SoC {oracle.final_soc:.3f}, "
                         f"{(cdcs - fuel) / (cdcs - bound) * 100:.0f} %")
            print(line, flush=True)
        print(f"{route}: " + ', '.join(f"{name} {s[0] / s[1] * 100:.1f} %" for name, s in route_sums.items()
                                       if s[1] > 0), flush=True)
    print("all routes: " + ', '.join(f"{name} {s[0] / s[1] * 100:.1f} %" for name, s in totals.items() if s[1] > 0))
    return 0


if __name__ == '__main__':
    sys.exit(main())
