"""fleet_eval: every commuter's validation trips driven by every strategy it has a plan for
(CDCS; the paper's SoC-reference law on the detailed plan and DP cost-to-go + PI on the DP
plan; the calibrated laws on each plan fleet_plan computed, phev_fleet.evaluation.STRATEGIES)
and the hindsight bound and the constant-lambda oracle, with the library plant (compiled,
no ROS in the loop), one Ray task per commuter.
Writes DIR/results/runs.parquet (one row per trip and strategy, fuel corrected to x_f)
and DIR/results/commuters.parquet (per commuter and strategy: like-for-like mean, saving
against CDCS, share of the bound's saving, compute seconds)."""

import argparse
import sys
from pathlib import Path

from phev_core.errors import one_line_errors
from phev_fleet import store
from phev_fleet.ray_support import add_ray_arguments, longest_first, run_on_ray
from phev_core.arguments import positive_int

RUN_FIELDS = ('commuter_id', 'trip', 'strategy', 'fuel_kg', 'final_soc', 'ah_throughput', 'fuel_at_xf_kg',
              'misses_target', 'seconds', 'lambda_star')
COMMUTER_FIELDS = ('commuter_id', 'distance_km', 'route_type', 'hilliness', 'band', 'strategy', 'trips_used', 'trips',
                   'fuel_at_xf_kg', 'saving_vs_cdcs_pct', 'saving_g_per_trip', 'share_of_bound_pct',
                   'share_of_oracle_pct',
                   'misses', 'eval_seconds')
STATUS_FIELDS = ('commuter_id', 'status', 'reason', 'task_seconds')


def build_parser():
    parser = argparse.ArgumentParser(prog='fleet_eval', description=__doc__.split('\n\n')[0].replace('\n', ' '))
    parser.add_argument('--fleet', required=True, help='fleet folder (fleet_synth, then fleet_plan)')
    parser.add_argument('--trips', type=positive_int, default=None, help='validation trips per commuter (default: all)')
    parser.add_argument('--no-bound', action='store_true', help='skip the hindsight bound')
    add_ray_arguments(parser)
    return parser


def evaluate(item):
    from phev_fleet.evaluation import evaluate_commuter
    runs, summary = evaluate_commuter(item['fleet'], item['commuter'], item['plans'], item['trips'], item['bound'])
    return dict(item['row'], runs=runs, summary=summary)


@one_line_errors('fleet_eval')
def main(argv=None):
    from phev_fleet.evaluation import plan_paths_of

    args = build_parser().parse_args(argv)
    fleet = Path(args.fleet)
    manifest = store.read_table(fleet / store.MANIFEST)
    index = store.read_table(fleet / store.PLAN_INDEX)
    if not manifest or not index:
        print(f"fleet_eval: error: {fleet}: needs {store.MANIFEST} and {store.PLAN_INDEX} (fleet_synth, fleet_plan)",
              file=sys.stderr)
        return 2
    items = []
    for commuter in manifest:
        plans = plan_paths_of(index, commuter['commuter_id'])
        if commuter['status'] == 'ok' and 'detailed' in plans:
            items.append(dict(row={'commuter_id': commuter['commuter_id']}, commuter=commuter,
                              plans=plans, trips=args.trips, bound=not args.no_bound, fleet=str(fleet)))
    rows = run_on_ray(args, evaluate, longest_first(items, lambda item: item['commuter']['distance_km']), 'fleet_eval')
    rows.sort(key=lambda row: row['commuter_id'])
    results = fleet / 'results'
    store.write_table([r for row in rows for r in row.get('runs', [])], results / 'runs.parquet', RUN_FIELDS)
    store.write_table([r for row in rows for r in row.get('summary', [])], results / 'commuters.parquet',
                      COMMUTER_FIELDS)
    store.write_table(rows, results / 'status.parquet', STATUS_FIELDS)
    failed = [row for row in rows if row['status'] != 'ok']
    skipped = len(manifest) - len(items)
    print(f"fleet_eval: {len(rows) - len(failed)} of {len(manifest)} commuters evaluated, {len(failed)} failed, "
          f"{skipped} without a usable plan; results in {results}")
    for row in failed:
        print(f"  {row['commuter_id']}: {row['reason']}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
