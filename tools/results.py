"""docs/results.md from the commute outputs: one table per question, every figure the
report's own (phev_comparison.report: the like-for-like trips, fuel at x_f, the shares of the
oracle's and the bound's savings), with the commands and the commit that made them.

Usage: python tools/results.py [--out-root out] [--routes gothenburg_commute hilly_cd ...]
                               [--fleet FLEET] [--fastsim-seconds S] [--output docs/results.md]
Run on a built tree (source install/setup.bash) after `commute` of each route into
out/<route> (`make run` writes out/gothenburg_commute). The reports of those folders are
written again on the way (the same report.md and report.csv, from the same bags). With
--fleet, the fleet table comes from that fleet's results (fleet_eval), with the fleet
report's own figures (phev_fleet.cli.fleet_report.strategy_summary). The road loads are
checked against FASTSim on every shipped validation trip (tools/fastsim_check.py).
"""

import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# the rows of the comparison table: the calibrated plans, the preview ECMS, the baseline and the yardsticks
ROWS = ('soc_ref_detailed', 'soc_ref_detailed_cal', 'soc_ref_simplified_cal', 'cost_to_go_cal',
        'soc_ref_detailed_preview', 'cdcs', 'constant_lambda_oracle', 'hindsight_bound_replay', 'hindsight_bound')


# The paper's Table 3 (all 5 commuter trips of its Gothenburg route, Autonomie): total Ah
# throughput, total fuel kg, mean final SoC, mean C-rate. Our default scenario is a
# synthetic stand-in for that route (bags/gothenburg_commute), so the absolute figures
# differ by design; the changes against CDCS are what the paper claims.
PAPER_TABLE3 = {'soc_ref_detailed': (209, 5.45, 0.295, 1.49), 'soc_ref_simplified': (210, 5.43, 0.291, 1.49),
                'cost_to_go': (211, 5.41, 0.287, 1.50), 'cdcs': (241, 5.85, 0.296, 1.71)}
# our calibrated laws beside the paper's row of the same law (the paper has no calibration)
TABLE3_ROWS = (('soc_ref_detailed', 'soc_ref_detailed'), ('soc_ref_simplified', 'soc_ref_simplified'),
               ('cost_to_go', 'cost_to_go'), ('soc_ref_detailed_cal', 'soc_ref_detailed'),
               ('soc_ref_simplified_cal', 'soc_ref_simplified'), ('cost_to_go_cal', 'cost_to_go'), ('cdcs', 'cdcs'))
TABLE3_ROUTE = 'gothenburg_commute'


def build_parser():
    parser = argparse.ArgumentParser(prog='results', description=__doc__.split('\n\n')[0].replace('\n', ' '))
    parser.add_argument('--out-root', default=str(ROOT / 'out'), help='folder holding one commute output per route')
    parser.add_argument('--routes', nargs='*', help='route folders under --out-root (default: every one with a report)')
    parser.add_argument('--fleet', help='a fleet folder evaluated by fleet_eval (default: no fleet table)')
    parser.add_argument('--fastsim-seconds', type=float, default=0.0,
                        help="the FASTSim check of the road loads on the first S s of each shipped validation trip "
                             "(default 0: the whole trips; tools/fastsim_check.py)")
    parser.add_argument('--output', default=str(ROOT / 'docs' / 'results.md'))
    return parser


def shown(path):
    """``path`` relative to the repository where it is inside it."""
    try:
        return Path(path).resolve().relative_to(ROOT)
    except ValueError:
        return path


def cell(value, unit='%', digits=1):
    return '-' if value is None or not math.isfinite(value) else f"{value:+.{digits}f} {unit}" if unit == '%' \
        else f"{round(value):.0f} %"


def table3_lines(table, trips):
    """The paper's Table 3 beside ours (the default scenario's report table: the paper's laws,
    uncalibrated, and CDCS), each with its change against CDCS."""
    from phev_comparison.report import STRATEGY_LABELS, change

    if 'cdcs' not in table:
        return []
    lines = ['## The paper\'s Table 3 against ours', '',
             f"Ours: {TABLE3_ROUTE}, the {trips} validation trips of the table (SYNTHETIC trips on a stand-in for the "
             "paper's route; the paper: its 5 logged trips in Autonomie). Fuel in kg as burnt (the paper's column); "
             "the change of fuel against CDCS is ours at x_f (charge-balanced), the paper's as burnt (its final SoCs "
             "are within 0.009 of each other). A calibrated row stands beside the paper's row of the same law (the "
             "paper's laws are not calibrated).", '',
             '| strategy | Ah (ours / paper) | fuel kg (ours / paper) | final SoC (ours / paper) | C-rate (ours / '
             'paper) '
             '| fuel vs CDCS (ours / paper) | Ah vs CDCS (ours / paper) |', '|---|---|---|---|---|---|---|']
    cdcs, paper_cdcs = table['cdcs'], PAPER_TABLE3['cdcs']
    for strategy, papers in TABLE3_ROWS:
        paper = PAPER_TABLE3[papers]
        if strategy not in table:
            continue
        row = table[strategy]
        ours_fuel = change(row['fuel_corrected_kg'], cdcs['fuel_corrected_kg'])
        ours_ah = change(row['ah_throughput'], cdcs['ah_throughput'])
        lines.append(f"| {STRATEGY_LABELS[strategy]} | {row['ah_throughput']:.0f} / {paper[0]} "
                     f"| {row['fuel_kg']:.2f} / {paper[1]:.2f} | {row['final_soc']:.3f} / {paper[2]:.3f} "
                     f"| {row['c_rate']:.2f} / {paper[3]:.2f} | {cell(ours_fuel)} / "
                     f"{cell(change(paper[1], paper_cdcs[1]))} "
                     f"| {cell(ours_ah)} / {cell(change(paper[0], paper_cdcs[0]))} |")
    return lines + ['']


def route_rows(out_dir):
    """(route, trips in the table, total trips, {strategy: (fuel at x_f vs CDCS %, oracle share %,
    bound share %)}, synthetic, the report's table)."""
    from phev_comparison.report import change, read_manifest, report

    _, runs, table = report(out_dir)
    manifest = read_manifest(out_dir)
    cdcs = table.get('cdcs')
    rows = {}
    for strategy, row in table.items():
        saving = change(row['fuel_corrected_kg'], cdcs['fuel_corrected_kg']) if cdcs else math.nan
        rows[strategy] = (saving, row['oracle_share_fuel'], row['bound_share_fuel'])
    trips = sorted({r.trip for r in runs})
    in_table = table['cdcs']['runs'] if cdcs else 0
    return ((manifest[0] if manifest else Path(out_dir).name), in_table, len(trips), rows,
            bool(manifest and manifest[2]),
            table)


def fleet_lines(fleet):
    """The fleet's table: per strategy, over the commuters whose CDCS run burns fuel, the
    median saving against CDCS, the share of them helped and the median shares of the
    bound's and the oracle's savings, as fleet_report computes them."""
    from phev_fleet import store
    from phev_fleet.cli.fleet_report import LABELS, ORACLE, PRECOMPUTED, electric_commuters, strategy_summary

    from phev_core.errors import InputError

    fleet = Path(fleet)
    table = fleet / 'results' / 'commuters.parquet'
    rows = store.read_table(table)
    if not rows:
        raise InputError(table, 'file', str(table), f"no fleet results (run fleet_eval --fleet {fleet})")
    strategies = [s for s in PRECOMPUTED + (ORACLE, 'hindsight_bound') if any(r['strategy'] == s for r in rows)]
    summary = strategy_summary(rows, strategies)
    commuters = len({r['commuter_id'] for r in rows})
    share = lambda value: '-' if not math.isfinite(value) else f"{value:.0f} %"
    lines = ['## The fleet', '',
             f"`{shown(fleet)}`: {commuters} SYNTHETIC commuters (fleet_synth, fleet_plan, fleet_eval; its own "
             f"report: fleet_report). Per commuter, fuel at x_f over its like-for-like trips against CDCS; medians "
             f"over the commuters whose CDCS runs burn fuel ({len(electric_commuters(rows))} commuters' trips stay "
             "electric under CDCS and are not counted).", '',
             "| strategy | commuters | median fuel at x_f vs CDCS | commuters helped "
             "| median share of the bound's saving | of the oracle's saving |", '|---|---|---|---|---|---|']
    for strategy in strategies:
        figures = summary[strategy]
        lines.append(f"| {LABELS[strategy]} | {figures['commuters']} | {cell(-figures['median_saving'])} "
                     f"| {share(figures['helped'])} | {share(figures['bound_share'])} "
                     f"| {share(figures['oracle_share']) if strategy != ORACLE else '100 %'} |")
    return lines + ['']


def shares_figure(results, path):
    """One bar per strategy and route: its share of the hindsight bound's fuel saving (the
    page's table), the constant-lambda oracle's as a line per route for reference."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from phev_comparison.report import STRATEGY_LABELS

    strategies = [s for s in ROWS if s not in ('cdcs', 'constant_lambda_oracle', 'hindsight_bound')]
    routes = [route for route, *_ in results]
    width = 0.8 / len(strategies)
    figure, axes = plt.subplots(figsize=(10, 5.2))
    for i, strategy in enumerate(strategies):
        shares = [rows[strategy][2] if strategy in rows else math.nan for _, _, _, rows, _, _ in results]
        axes.bar([r + (i - (len(strategies) - 1) / 2) * width for r in range(len(routes))],
                 [share if math.isfinite(share) else 0.0 for share in shares], width,
                 label=STRATEGY_LABELS[strategy])
    for r, (_, _, _, rows, _, _) in enumerate(results):
        oracle = rows.get('constant_lambda_oracle', (math.nan,) * 3)[2]
        if math.isfinite(oracle):
            axes.hlines(oracle, r - 0.45, r + 0.45, colors='black', linestyles='dashed',
                        label='constant-lambda oracle' if r == 0 else None)
        if not any(math.isfinite(row[2]) for row in rows.values()):
            axes.text(r, 5.0, 'no trip that every\nstrategy completed\nwithin 0.005 of x_f', ha='center', fontsize=7)
    axes.axhline(100.0, color='grey', linewidth=0.8)
    axes.set_xticks(range(len(routes)), routes)
    axes.set_ylabel("share of the hindsight bound's fuel saving, %")
    axes.set_title("Fuel at x_f saved against CDCS, as a share of what the bound saves (validation trips)")
    axes.legend(fontsize=7, ncol=4, loc='upper center', bbox_to_anchor=(0.5, -0.08), frameon=False)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def main(argv=None):
    from phev_comparison.report import STRATEGY_LABELS
    from phev_core.errors import InputError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not math.isfinite(args.fastsim_seconds) or args.fastsim_seconds < 0:
        parser.error(f"--fastsim-seconds = {args.fastsim_seconds}: a duration >= 0")
    root = Path(args.out_root)
    folders = [root / name for name in args.routes] if args.routes else \
        sorted(p for p in root.iterdir() if (p / 'report.md').is_file()) if root.is_dir() else []
    if not folders:
        print(f"results: error: no commute output under {root} (run `make run` or `commute --out {root}/<route>`)",
              file=sys.stderr)
        return 2
    results = []
    for folder in folders:
        try:
            results.append(route_rows(folder))
        except InputError as error:
            print(f"results: error: {error}", file=sys.stderr)
            return 2
        print(f"results: {folder.name} read", flush=True)
    from phev_core.provenance import source_version

    lines = ['# Results', '',
             f"Written by `python tools/results.py {' '.join(argv if argv is not None else sys.argv[1:])}` at "
             f"{source_version(ROOT)} from the reports of "
             f"{', '.join(f'`{shown(f)}`' for f in folders)}; each made by `commute --scenario "
             f"bags/<route>/scenario.yaml "
             "--out out/<route>` (`make run` for gothenburg_commute). Do not edit: run the tool again.", '',
             "Every figure is the report's: fuel at x_f (charge-balanced) against CDCS and the shares of the "
             "constant-lambda oracle's and of the hindsight bound's fuel saving, over the trips every strategy "
             "completed within 0.005 of x_f (like for like; the report lists the trips left out and why). Plans are "
             "computed and calibrated on each route's training trips only; these are its validation trips.", '']
    for route, trips, _, _, _, table in results:
        if route == TABLE3_ROUTE:
            lines += table3_lines(table, trips)
    lines += ['## Fuel at x_f against CDCS', '',
              '| strategy | ' + ' | '.join(f"{route}{' (SYNTHETIC)' if synthetic else ''}, {n} of {total} trips"
                                          for route, n, total, _, synthetic, _ in results) + ' |',
              '|---|' + '---|' * len(results)]
    for strategy in ROWS:
        lines.append(f"| {STRATEGY_LABELS[strategy]} | " + ' | '.join(
            cell(rows[strategy][0]) if strategy in rows else '-' for _, _, _, rows, _, _ in results) + ' |')
    for title, index in (("Share of the constant-lambda oracle's saving", 1), ("Share of the hindsight bound's saving",
                                                                               2)):
        lines += ['', f'## {title}', '',
                  '| strategy | ' + ' | '.join(route for route, *_ in results) + ' |', '|---|' + '---|' * len(results)]
        for strategy in ROWS:
            if strategy == 'cdcs':
                continue
            lines.append(f"| {STRATEGY_LABELS[strategy]} | " + ' | '.join(
                cell(rows[strategy][index], unit='share') if strategy in rows else '-'
                for _, _, _, rows, _, _ in results) + ' |')
    sys.path.insert(0, str(ROOT / 'tools'))
    from fastsim_check import table_lines as fastsim_lines

    lines += [''] + fastsim_lines(ROOT / 'bags', args.fastsim_seconds)
    if args.fleet:
        try:
            lines += [''] + fleet_lines(args.fleet)
        except InputError as error:
            print(f"results: error: {error}", file=sys.stderr)
            return 2
    else:
        lines += ['', '## The fleet', '', "Not on this page: `python tools/results.py --fleet F` after `fleet_eval "
                  "--fleet F` adds it. The last 50-commuter fleet's report: docs/fleet/fleet_report.md."]
    lines += ['', "Why the ECMS with a preview (`soc_ref_detailed_preview`): docs/decomposition.md measures what each "
              "freedom of the bound is worth; the engine decision's foresight is most of the gap.", '']
    output = Path(args.output)
    output.parent.mkdir(parents=True, exist_ok=True)
    figure = output.with_name('fig_results_shares.png')
    shares_figure(results, figure)
    lines[lines.index("## Fuel at x_f against CDCS")] = \
        f"![Each strategy's share of the bound's saving, per route]({figure.name})\n\n## Fuel at x_f against CDCS"
    output.write_text('\n'.join(lines))
    print(f"results: {output} written")
    return 0


if __name__ == '__main__':
    sys.exit(main())
