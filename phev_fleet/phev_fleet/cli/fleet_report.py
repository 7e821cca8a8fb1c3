"""fleet_report: the fleet's results as report.md and figures: the distribution of
charge-corrected fuel savings against CDCS per strategy (histogram and CDF PNGs), the
median saving and the share of commuters helped by distance band and route type, the
hindsight bound's share, and the compute cost per commuter (planning and evaluation
seconds). Reads only the Parquet tables (fleet.parquet, plans/index.parquet, results/)."""

import argparse
import math
import statistics
import sys
from pathlib import Path

from phev_core.charge_balance import SOC_TARGET_TOLERANCE
from phev_core.errors import one_line_errors
from phev_fleet import store
from phev_fleet.evaluation import ORACLE, STRATEGIES

LABELS = {**{s.name: s.label for s in STRATEGIES}, ORACLE: 'constant-lambda oracle',
          'hindsight_bound': 'hindsight bound'}
# the plans' strategies, in the report's column order (CDCS is what they are measured against)
PRECOMPUTED = tuple(s.name for s in STRATEGIES if s.name != 'cdcs')


def build_parser():
    parser = argparse.ArgumentParser(prog='fleet_report', description=__doc__.split('\n\n')[0].replace('\n', ' '))
    parser.add_argument('--fleet', required=True, help='fleet folder with results (fleet_eval)')
    return parser


def finite(values):
    return [v for v in values if v is not None and math.isfinite(v)]


def helped_pct(values):
    """The share of the commuters a strategy saved fuel for, per cent (``values``: finite savings)."""
    return sum(v > 0 for v in values) / len(values) * 100.0


def electric_commuters(rows):
    """The commuters whose like-for-like trips stay electric under CDCS (no fuel to save)."""
    return sorted({r['commuter_id'] for r in rows if r['strategy'] == 'cdcs' and r['trips_used']
                   and not math.isfinite(r['saving_vs_cdcs_pct'])})


def strategy_summary(rows, strategies):
    """Per strategy, over the commuters whose CDCS run burns fuel: their number, the median
    saving against CDCS %, the share of them it helps %, the median grams saved per trip and
    the median shares of the bound's and the oracle's savings % (NaN where none). On trips
    that stay electric under CDCS the "saving" is the charge correction of small SoC
    differences, not fuel, and a share of it is noise."""
    median = lambda values: statistics.median(values) if values else math.nan
    summary = {}
    for strategy in strategies:
        mine = [r for r in rows if r['strategy'] == strategy and r['saving_vs_cdcs_pct'] is not None
                and math.isfinite(r['saving_vs_cdcs_pct'])]
        savings = [r['saving_vs_cdcs_pct'] for r in mine]
        summary[strategy] = dict(
            commuters=len(mine), median_saving=median(savings),
            helped=helped_pct(savings) if savings else math.nan,
            grams_per_trip=median(finite(r['saving_g_per_trip'] for r in mine)),
            bound_share=median(finite(r['share_of_bound_pct'] for r in mine)),
            oracle_share=median(finite(r.get('share_of_oracle_pct', math.nan) for r in mine)))
    return summary


def summary_line(values):
    values = finite(values)
    if not values:
        return 'no commuter with a like-for-like trip'
    helped = helped_pct(values)
    # no mean: a commuter whose trips stay nearly electric has a CDCS fuel of grams, and its
    # percentage would swamp it (the grams per trip are given beside it)
    return (f"median {statistics.median(values):+.1f} %, helps {helped:.0f} % of {len(values)} commuters "
            "with a like-for-like trip")


def target_line(rows, median_target=4.0, helped_target=80.0):
    """The calibrated plans' fleet target: the precomputed strategy with the best median saving
    (one strategy for the whole fleet, not the best per commuter), its median and share of
    commuters helped, among those whose CDCS run burns fuel, each with its verdict."""
    candidates = []
    for strategy in PRECOMPUTED:
        values = finite(r['saving_vs_cdcs_pct'] for r in rows if r['strategy'] == strategy)
        if values:
            candidates.append((statistics.median(values), helped_pct(values), strategy, len(values)))
    if not candidates:
        return None
    median, helped, strategy, count = max(candidates)
    verdict = lambda value, target, unit: 'met' if value >= target else f"missed by {target - value:.1f} {unit}"
    return (f"- Target (median saving >= {median_target:g} % and >= {helped_target:g} % of the commuters helped, the "
            f"best precomputed strategy): {LABELS[strategy]}, median {median:+.1f} % "
            f"({verdict(median, median_target, 'points')}), helps {helped:.0f} % of {count} "
            f"({verdict(helped, helped_target, 'points')})")


def plot(rows, strategies, out):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    figures = []
    fig, ax = plt.subplots(figsize=(7, 4))
    for strategy in strategies:
        values = finite(r['saving_vs_cdcs_pct'] for r in rows if r['strategy'] == strategy)
        if values:
            ax.hist(values, bins=min(30, max(5, len(values) // 3)), alpha=0.5, label=LABELS.get(strategy, strategy))
    ax.set(xlabel='fuel saving at x_f vs CDCS [%] (SYNTHETIC fleet)', ylabel='commuters')
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / 'fig_fleet_savings_hist.png', dpi=120)
    figures.append('fig_fleet_savings_hist.png')
    fig, ax = plt.subplots(figsize=(7, 4))
    for strategy in strategies:
        values = np.sort(finite(r['saving_vs_cdcs_pct'] for r in rows if r['strategy'] == strategy))
        if values.size:
            ax.step(values, np.arange(1, values.size + 1) / values.size, where='post',
                    label=LABELS.get(strategy, strategy))
    ax.set(xlabel='fuel saving at x_f vs CDCS [%] (SYNTHETIC fleet)', ylabel='share of commuters (CDF)')
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / 'fig_fleet_savings_cdf.png', dpi=120)
    figures.append('fig_fleet_savings_cdf.png')
    plt.close('all')
    return figures


@one_line_errors('fleet_report')
def main(argv=None):
    args = build_parser().parse_args(argv)
    fleet = Path(args.fleet)
    rows = store.read_table(fleet / 'results' / 'commuters.parquet')
    if not rows:
        print(f"fleet_report: error: {fleet / 'results' / 'commuters.parquet'}: no results (run fleet_eval)",
              file=sys.stderr)
        return 2
    manifest = store.read_table(fleet / store.MANIFEST)
    index = store.read_table(fleet / store.PLAN_INDEX)
    status = store.read_table(fleet / 'results' / 'status.parquet')
    strategies = [s for s in PRECOMPUTED + (ORACLE, 'hindsight_bound') if any(r['strategy'] == s for r in rows)]
    lines = [f"# Fleet report: {fleet.name} (SYNTHETIC commuters)", '',
             f"{len(manifest)} commuters; {sum(r['status'] == 'ok' for r in index)} of {len(index)} plans ok; "
             f"{sum(r['status'] == 'ok' for r in status)} commuters evaluated. Savings: fuel corrected to x_f, "
             f"like-for-like over the trips every strategy completed within {SOC_TARGET_TOLERANCE} of x_f, against "
             f"CDCS. A commuter "
             "whose charge-corrected CDCS fuel is not positive (trips that stay electric) has no percentage.", '',
             '## Fuel saving against CDCS, per commuter', '']
    summary = strategy_summary(rows, strategies)
    for strategy in strategies:
        figures = summary[strategy]
        lines.append(f"- {LABELS[strategy]}: " + summary_line(r['saving_vs_cdcs_pct'] for r in rows
                                                                 if r['strategy'] == strategy)
                     + (f"; median {figures['grams_per_trip']:+.0f} g of fuel per trip"
                        if math.isfinite(figures['grams_per_trip']) else ''))
    target = target_line(rows)
    if target:
        lines.append(target)
    electric = electric_commuters(rows)
    if electric:
        lines.append(f"- {len(electric)} commuters' like-for-like trips stay electric under CDCS (no fuel to save; "
                     "not in these figures)")
    for strategy in strategies[:-1] if 'hindsight_bound' in strategies else []:
        figures = summary[strategy]
        if math.isfinite(figures['bound_share']):
            lines.append(f"- {LABELS[strategy]}: median share of the bound's saving {figures['bound_share']:.0f} %"
                         + (f", of the oracle's {figures['oracle_share']:.0f} %"
                            if math.isfinite(figures['oracle_share']) and strategy != ORACLE else ''))
    for key, title in (('band', 'distance band'), ('route_type', 'route type'), ('hilliness', 'hilliness')):
        lines += ['', f'## By {title}', '',
                  f"| {title} | commuters | " + ' | '.join(LABELS[s] for s in strategies) + ' |',
                  '|---|---|' + '---|' * len(strategies)]
        # distance bands in distance order ('8-16 km' after '0-8 km', not after '48-81 km')
        order = (lambda v: (float(v.split('-')[0].rstrip('+ km')), v)) if key == 'band' else (lambda v: v)
        for value in sorted({r[key] for r in rows}, key=order):
            group = [r for r in rows if r[key] == value]
            cells = []
            for strategy in strategies:
                values = finite(r['saving_vs_cdcs_pct'] for r in group if r['strategy'] == strategy)
                cells.append(f"{statistics.median(values):+.1f} % (helps {sum(v > 0 for v in values)}/{len(values)})"
                             if values else '-')
            lines.append(f"| {value} | {len({r['commuter_id'] for r in group})} | " + ' | '.join(cells) + ' |')
    plan_seconds = {}
    for row in index:
        plan_seconds[row['commuter_id']] = plan_seconds.get(row['commuter_id'], 0.0) + (row.get('task_seconds') or 0.0)
    eval_seconds = {r['commuter_id']: r['eval_seconds'] for r in rows}
    lines += ['', '## Compute cost per commuter', '',
              f"- planning (all methods, task seconds): median {statistics.median(plan_seconds.values()):.1f} s, "
              f"max {max(plan_seconds.values()):.1f} s" if plan_seconds else '- planning: no plans',
              f"- evaluation (every strategy and the bound on the validation trips): median "
              f"{statistics.median(eval_seconds.values()):.1f} s, max {max(eval_seconds.values()):.1f} s"]
    failed = [r for r in index if r['status'] != 'ok'] + [r for r in status if r['status'] != 'ok']
    if failed:
        lines += ['', '## Failed', ''] + [
            f"- {r['commuter_id']} {r.get('method', 'eval')}: {r['reason']}" for r in failed]
    figures = plot(rows, strategies, fleet)
    lines += ['', 'Figures: ' + ', '.join(figures)]
    (fleet / 'fleet_report.md').write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))
    print(f"\nfleet_report: {fleet / 'fleet_report.md'}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
