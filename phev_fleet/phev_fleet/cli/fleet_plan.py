"""fleet_plan: the plans of every commuter of a fleet (one Ray task per commuter and
method), each calibrated in closed loop on the commuter's training trips, written as plan bags under
DIR/plans/<shard>/<commuter>/<method> with the index
DIR/plans/index.parquet (commuter, method, status, reason, predicted cost, solve time,
size). Idempotent: a rerun skips every plan whose bag is there and loads; a failure (an
infeasible final SoC, a bad trip) is recorded with its reason and never stops the rest."""

import argparse
import sys
from pathlib import Path

from phev_core.errors import one_line_errors
from phev_fleet import store
from phev_fleet.ray_support import add_ray_arguments, longest_first, run_on_ray

INDEX_FIELDS = ('commuter_id', 'method', 'status', 'reason', 'predicted_cost_eur', 'predicted_fuel_kg',
                'solve_time_s', 'task_seconds', 'size_bytes', 'path')
DEFAULT_METHODS = ('detailed', 'dp')


def build_parser():
    parser = argparse.ArgumentParser(prog='fleet_plan', description=__doc__.split('\n\n')[0].replace('\n', ' '))
    parser.add_argument('--fleet', required=True, help='fleet folder made by fleet_synth')
    parser.add_argument('--methods', default=','.join(DEFAULT_METHODS),
                        help='plan methods, comma-separated (default %(default)s; also simplified, dp_expected, '
                             'and detailed_preview: the detailed plan calibrated for the ECMS with a preview)')
    parser.add_argument('--calibration', help="calibration settings, a file like phev_comparison's "
                        "config/calibration.yaml (default: that file); plans already there are kept as they are")
    add_ray_arguments(parser)
    return parser


def bag_size(path):
    return sum(f.stat().st_size for f in Path(path).iterdir() if f.is_file())


def calibrated(plan, scenario, controller='', settings_path=None):
    """The plan calibrated in closed loop on the commuter's training trips (phev_comparison.calibration)
    for the ECMS variant ``controller`` (phev_comparison.strategies.CONTROLLERS), with the
    calibration settings of ``settings_path`` (None: phev_comparison's config/calibration.yaml)."""
    from phev_comparison.calibration import CalibrationSettings, calibrate_plan
    from phev_comparison.run_spec import ecms_variant_settings
    from phev_core.trip_bag import read_trip_bag
    from phev_fleet.ray_support import vehicle_model

    period, preview = ecms_variant_settings(controller)
    trips = [read_trip_bag(bag) for bag in scenario.training]
    plan, _ = calibrate_plan(vehicle_model(), plan, trips, scenario.initial_soc,
                             CalibrationSettings.from_config(settings_path).for_controller(controller), jobs=1,
                             decision_period_s=period, preview=preview)
    return plan


def plan_commuter(item):
    """One commuter's plan for one method, calibrated on its training trips (a Ray task)."""
    from phev_fleet.ray_support import vehicle_model
    from phev_planner.plan_store import stored_or_computed_plan

    row = dict(item['row'])
    plan, computed = stored_or_computed_plan(item['fleet'], row['commuter_id'], item['planner_method'], vehicle_model(),
                                             refine=lambda plan, scenario: calibrated(plan, scenario,
                                                                                      item['controller'],
                                                                                      item['calibration']),
                                             key=row['method'])
    return dict(row, status='ok', reason='', predicted_cost_eur=plan.predicted_cost_eur,
                predicted_fuel_kg=plan.predicted_fuel_kg, solve_time_s=plan.solve_time_s,
                size_bytes=bag_size(Path(item['fleet']) / item['path']), path=item['path'], skipped=not computed)


def plan_items(fleet, keys, manifest=None, calibration=None):
    """The task items: one per commuter of the manifest that synthesised ok, and plan key
    ((key, planner method, ECMS variant), parse_plan_keys), the longest routes first;
    ``calibration`` the calibration settings file (None: the package's)."""
    manifest = store.read_table(Path(fleet) / store.MANIFEST) if manifest is None else manifest
    return longest_first([dict(row={'commuter_id': c['commuter_id'], 'method': key}, scenario=c['scenario'],
                               fleet=str(fleet), distance_km=c['distance_km'], planner_method=method,
                               controller=controller, calibration=calibration,
                               path=str(store.plan_dir(fleet, c['commuter_id'], key).relative_to(fleet)))
                          for c in manifest if c['status'] == 'ok' for key, method, controller in keys],
                         lambda item: item['distance_km'])


@one_line_errors('fleet_plan')
def main(argv=None):
    from phev_comparison.strategies import parse_plan_keys
    from phev_planner.methods import PLANNER_METHODS

    args = build_parser().parse_args(argv)
    fleet = Path(args.fleet)
    keys = parse_plan_keys(args.methods, PLANNER_METHODS)          # an unknown method: one line (one_line_errors)
    methods = [key for key, _, _ in keys]
    manifest = store.read_table(fleet / store.MANIFEST)
    if not manifest:
        print(f"fleet_plan: error: {fleet / store.MANIFEST}: no fleet manifest (run fleet_synth first)",
              file=sys.stderr)
        return 2
    calibration = None
    if args.calibration is not None:
        from phev_comparison.calibration import CalibrationSettings

        calibration = str(Path(args.calibration).resolve())
        CalibrationSettings.from_config(calibration)        # a bad file: one line now, not one per task
    items = plan_items(fleet, keys, manifest, calibration)
    previous = {(row['commuter_id'], row['method']): row for row in store.read_table(fleet / store.PLAN_INDEX)}
    rows = run_on_ray(args, plan_commuter, items, 'fleet_plan')
    for row in rows:     # a plan kept from an earlier run keeps the compute time it cost then
        earlier = previous.get((row['commuter_id'], row['method']))
        if row.get('skipped') and earlier and earlier.get('task_seconds') is not None:
            row['task_seconds'] = earlier['task_seconds']
    # the index keeps the plans of the methods not asked for this time: adding a method to a
    # fleet (--methods dp_expected) must not drop the plans fleet_eval drives beside it
    kept = [row for (_, method), row in previous.items() if method not in methods]
    store.write_table(sorted(rows + kept, key=lambda row: (row['commuter_id'], row['method'])),
                      fleet / store.PLAN_INDEX, INDEX_FIELDS)
    rows.sort(key=lambda row: (row['commuter_id'], row['method']))
    done = sum(row['status'] == 'ok' for row in rows)
    skipped = sum(bool(row.get('skipped')) for row in rows)
    others = f" (and {len(kept)} of other methods, kept)" if kept else ''
    print(f"fleet_plan: {done} of {len(rows)} plans ok ({skipped} already there), {len(rows) - done} failed; "
          f"index {fleet / store.PLAN_INDEX}{others}")
    for row in rows:
        if row['status'] != 'ok':
            print(f"  {row['commuter_id']} {row['method']}: {row['reason']}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
