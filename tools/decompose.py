"""The gap between the constant-lambda ECMS and the hindsight bound, one freedom at a time,
on the shipped validation trips: writes docs/decomposition.md (or --out).

Per trip, fuel at x_f (charge-balanced with the vehicle's charge-sustaining lambda, the
CDCS baseline's price) of:
- CDCS, the baseline; the constant-lambda oracle (the ECMS with lambda* in hindsight) with
  its engine decided every 2 s (the comparison's) and every 1 s;
- the hindsight bound on the plant's gear schedule (the comparison's yardstick), on free
  gears, and its decisions replayed in the plant;
- the same DP on the planning model (the quasi-static costs the ECMS splits with instead of
  the plant's maps), its decisions replayed in the plant;
- a constant price with the engine decided by a DP over a preview of H s of the trip as
  driven, split on the plant's maps (phev_planner.preview), lambda bisected in hindsight so
  that the replay lands on x_f: what foresight is worth as a function of H;
- the same with the preview after the current second predicted from the route model and
  the car's own speed (``--predicted``, H s): what a causal controller could take of it;
- the same at one horizon (``--known-horizon``, default 30 s) with one part of the
  prediction taken from the trip as driven, the speed or the road's grade, and with both:
  which part's error costs what.

Usage: python tools/decompose.py [--routes hilly_cd ...] [--horizons 1,2,10,30,120,0] [--predicted 10,30,60]
                                [--known-horizon 30] [--out FILE]
(horizon 0: the whole trip). Run on a built tree (source install/setup.bash).
"""

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


# the parts of the prediction the --known-horizon rows take from the trip as driven
KNOWN_PARTS = (('speed',), ('grade',), ('speed', 'grade'))


def predicted_cases(predicted_horizons, known_horizon):
    """The rows with a predicted preview, (name, horizon, parts known): one per predicted
    horizon, then one per KNOWN_PARTS at ``known_horizon`` (None: none)."""
    cases = [(f'predicted_{horizon}', horizon, ()) for horizon in predicted_horizons]
    if known_horizon is not None:
        cases += [(f"predicted_{known_horizon}_known_{'+'.join(known)}", known_horizon, known)
                  for known in KNOWN_PARTS]
    return cases


def measure_trip(model, route_model, trip, scenario, horizons, predicted_horizons, log, known_horizon=None):
    from phev_comparison.library_engine import drive
    from phev_comparison.run_spec import ecms_variant_settings
    from phev_comparison.yardsticks import plant_bound, replay_bound
    from phev_ecms.equivalence import CDCSLaw, LawSettings
    from phev_ecms.oracle import constant_lambda_oracle
    from phev_plant_sim.plant import PlantConfig, simulate
    from phev_plant_sim.replay import ReplayController, gear_schedule
    from phev_planner.hindsight import hindsight_bound
    from phev_planner.preview import predicted_stages, preview_decisions, stage_options

    v = model.vehicle
    x0, xf = scenario.initial_soc, scenario.final_soc
    config = PlantConfig(initial_soc=x0)
    rows = {}

    def record(name, fuel, soc, started):
        rows[name] = (fuel, soc)
        log(f"    {name}: fuel {fuel:.4f} kg, final SoC {soc:.4f} ({time.monotonic() - started:.1f} s)")

    started = time.monotonic()
    settings = LawSettings(final_soc=xf)
    cdcs = drive(model, trip, CDCSLaw(xf, settings.lambda0, settings.kp, settings.ki), config, record=False).result
    record('cdcs', cdcs.fuel_kg, cdcs.final_soc, started)
    for period in (2.0, 1.0):
        started = time.monotonic()
        oracle = constant_lambda_oracle(
            lambda law: drive(model, trip, law, config, decision_period_s=period, record=False).result, xf, trip.name)
        record(f'oracle_{period:g}s', oracle.fuel_kg, oracle.final_soc, started)
    # the ECMS of the soc_ref_detailed_preview strategy (causal but for lambda*)
    period, preview = ecms_variant_settings('preview')
    started = time.monotonic()
    oracle = constant_lambda_oracle(
        lambda law: drive(model, trip, law, config, decision_period_s=period, record=False, preview=preview).result,
        xf, trip.name, route=route_model)
    record('oracle_preview_ecms', oracle.fuel_kg, oracle.final_soc, started)
    started = time.monotonic()
    bound = plant_bound(model, trip, x0, xf, config)
    record('bound', bound.fuel_kg, bound.final_soc, started)
    started = time.monotonic()
    replay = replay_bound(v, trip, bound, config)
    record('bound_replay', replay['fuel_kg'], replay['final_soc'], started)
    started = time.monotonic()
    free = hindsight_bound(model, trip, x0, xf)
    record('bound_free_gears', free.fuel_kg, free.final_soc, started)
    started = time.monotonic()
    on_model = hindsight_bound(model, trip, x0, xf, physics='model')
    result = simulate(v, trip, ReplayController(v, on_model.engine_on, on_model.engine_torque,
                                                on_model.inverter_idle), config)
    record('model_dp_replay', result.fuel_kg, result.final_soc, started)
    gears = gear_schedule(v, trip, config)
    options = stage_options(model, trip, x0, xf, gears)
    for horizon in horizons:
        started = time.monotonic()

        def run(law, horizon=horizon):
            on, torque, idle = preview_decisions(options, law.lambda0, horizon)
            return simulate(v, trip, ReplayController(v, on, torque, idle), config)
        found = constant_lambda_oracle(run, xf, trip.name)
        record(f'preview_{horizon}', found.fuel_kg, found.final_soc, started)
    for name, horizon, known in predicted_cases(predicted_horizons, known_horizon):
        started = time.monotonic()
        predicted = predicted_stages(model, route_model, trip, x0, xf, horizon, gears,
                                     (config.upshift_speed, config.downshift_speed), known=known)

        def run(law, predicted=predicted):
            on, torque, idle = preview_decisions(options, law.lambda0, predicted=predicted)
            return simulate(v, trip, ReplayController(v, on, torque, idle), config)
        found = constant_lambda_oracle(run, xf, trip.name)
        record(name, found.fuel_kg, found.final_soc, started)
        del predicted
    return rows


LABELS = {'cdcs': 'CDCS (the baseline)',
          'oracle_2s': 'constant-lambda ECMS, lambda* in hindsight (engine every 2 s: the oracle)',
          'oracle_1s': 'the same, engine decided every 1 s',
          'oracle_preview_ecms': 'the ECMS with a 30 s preview predicted from the route model and its own state '
                                 '(soc_ref_detailed_preview\'s controller: causal), lambda* in hindsight, its split on '
                                 'the planning model, engine every 1 s',
          'model_dp_replay': 'DP on the planning model (the ECMS\'s quasi-static costs), replayed in the plant',
          'bound_free_gears': 'hindsight bound on free gears',
          'bound': 'hindsight bound on the plant\'s gear schedule (the yardstick)',
          'bound_replay': 'the bound\'s decisions replayed in the plant'}


def label(name):
    if '_known_' in name:
        horizon, parts = name.split('_')[1], name.split('_known_')[1].split('+')
        return (f"the same with {horizon} s predicted, but the trip's own {' and '.join(parts)} in the prediction "
                "(the rest as predicted)")
    if name.startswith('predicted_'):
        return (f"the same with the {name.split('_')[1]} s after the current second predicted from the route model "
                "and the car's speed")
    if name.startswith('preview_'):
        horizon = int(name.split('_')[1])
        what = 'the whole trip' if horizon == 0 else f'{horizon} s'
        return f'constant lambda in hindsight, engine by a DP over a preview of {what}, split on the plant\'s maps'
    return LABELS[name]


def write(out, results, horizons, predicted_horizons, kg_per_soc, seconds, known_horizon=None):
    from phev_core.charge_balance import SOC_TARGET_TOLERANCE

    order = ['cdcs', 'oracle_2s', 'oracle_1s'] + [f'preview_{h}' for h in horizons] + \
        [name for name, _, _ in predicted_cases(predicted_horizons, known_horizon)] + ['oracle_preview_ecms'] + \
        ['model_dp_replay', 'bound_replay', 'bound', 'bound_free_gears']
    from phev_core.provenance import source_version

    lines = ['# The gap between the ECMS and the hindsight bound, one freedom at a time', '',
             f"Written by `python tools/decompose.py {' '.join(sys.argv[1:])}` at {source_version(ROOT)} "
             f"in {seconds / 60:.0f} min; every shipped validation "
             "trip. Do not edit: run the tool again.", '',
             f"Fuel at x_f: fuel + (x_f - final SoC) x {kg_per_soc:.3f} kg per unit SoC (the vehicle's "
             "charge-sustaining lambda, CDCS's price, at 2.35 EUR/kg). Share = (CDCS - row) / (CDCS - bound), "
             "summed over the route's trips, and per trip. A run that ends more than 0.005 from x_f is marked off: its "
             "linear correction is coarse, so its route has no share (the constant-lambda searches jump there: no "
             "constant lambda lands). The rows with a preview or the bound's decisions "
             "are relaxations that measure, not causal controllers: lambda and the trip are known in hindsight.", '']
    routes = sorted(results)
    for route in routes:
        trips = results[route]
        lines += [f"## {route} ({len(trips)} trips: {', '.join(sorted(trips))})", '',
                  '| row | fuel at x_f kg | share of the bound\'s saving | per trip, % | final SoC |',
                  '|---|---|---|---|---|']
        corrected = {t: {name: fuel + (final_soc_target - soc) * kg_per_soc for name, (fuel, soc) in rows.items()}
                     for t, (rows, final_soc_target) in trips.items()}
        base = sum(c['cdcs'] for c in corrected.values())
        bound = sum(c['bound'] for c in corrected.values())
        for name in order:
            if not all(name in c for c in corrected.values()):
                continue
            total = sum(c[name] for c in corrected.values())
            off = [t for t in sorted(trips) if abs(trips[t][0][name][1] - trips[t][1]) > SOC_TARGET_TOLERANCE]
            share = (base - total) / (base - bound) * 100 if base > bound else math.nan
            route_share = f"{share:.0f} %" if not off else f"- ({len(off)} of {len(trips)} off x_f)"
            per_trip = ', '.join(f"{(c['cdcs'] - c[name]) / (c['cdcs'] - c['bound']) * 100:.0f}"
                                 f"{' (off)' if t in off else ''}" if c['cdcs'] > c['bound'] else '-'
                                 for t, c in sorted(corrected.items()))
            socs = ', '.join(f"{trips[t][0][name][1]:.3f}" for t in sorted(trips))
            lines.append(f"| {label(name)} | {total:.4f} | {route_share} | {per_trip} | {socs} |")
        lines.append('')
    Path(out).write_text('\n'.join(lines) + '\n')


def whole_seconds(text, option, least):
    """The comma-separated whole seconds of an option, each >= ``least``; None (and one
    line on stderr naming the option and the value) where they are not."""
    try:
        values = [int(h) for h in text.split(',')]
        if all(h >= least for h in values):
            return values
    except ValueError:
        pass
    print(f"decompose: error: {option} {text!r}: expected whole seconds >= {least}, comma-separated", file=sys.stderr)
    return None


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--routes', nargs='*', help='scenario folders under bags/ (default: every shipped one)')
    parser.add_argument('--horizons', default='1,2,10,30,120,0', help='preview horizons in s, 0 = the whole trip')
    parser.add_argument('--predicted', default='10,30,60',
                        help="horizons in s (>= 2) of the preview predicted from the route model, '' for none")
    parser.add_argument('--known-horizon', default='30',
                        help="horizon in s (>= 2) of the rows with a part of the prediction known, '' for none")
    parser.add_argument('--out', default=str(ROOT / 'docs' / 'decomposition.md'))
    args = parser.parse_args(argv)
    from phev_core.charge_balance import kg_per_unit_soc
    from phev_core.quasi_static import fit_quasi_static_model
    from phev_core.scenario import find_scenarios
    from phev_planner.scenario_route import fit_scenario_route
    from phev_core.trip_bag import read_trip_bag
    from phev_core.vehicle import default_vehicle_path, load_vehicle
    from phev_ecms.equivalence import LawSettings

    horizons = whole_seconds(args.horizons, '--horizons', 0)
    predicted_horizons = whole_seconds(args.predicted, '--predicted', 2) if args.predicted.strip() else []
    if horizons is None or predicted_horizons is None:
        return 2
    known_horizon = None
    if args.known_horizon.strip():
        values = whole_seconds(args.known_horizon, '--known-horizon', 2)
        if values is None:
            return 2
        if len(values) != 1:
            print(f"decompose: error: --known-horizon {args.known_horizon!r}: expected one horizon", file=sys.stderr)
            return 2
        known_horizon = values[0]
    model = fit_quasi_static_model(load_vehicle(default_vehicle_path()))
    began = time.monotonic()
    results = {}
    for path in find_scenarios(ROOT / 'bags'):
        if args.routes and path.parent.name not in args.routes:
            continue
        scenario, fit = fit_scenario_route(path)
        for bag in scenario.validation:
            trip = read_trip_bag(bag)
            print(f"{scenario.route_id} {trip.name} ({trip.duration_s / 60:.0f} min):", flush=True)
            rows = measure_trip(model, fit.model, trip, scenario, horizons, predicted_horizons,
                                lambda text: print(text, flush=True), known_horizon)
            results.setdefault(scenario.route_id, {})[trip.name] = (rows, scenario.final_soc)
    write(args.out, results, horizons, predicted_horizons, kg_per_unit_soc(LawSettings().lambda0),
          time.monotonic() - began, known_horizon)
    print(f"decompose: {args.out} written ({time.monotonic() - began:.0f} s)")
    return 0


if __name__ == '__main__':
    sys.exit(main())
