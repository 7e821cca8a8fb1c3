"""docs/results.md from the commute outputs: one table per question, every figure the
report's own (phev_bringup.report: the like-for-like trips, fuel at x_f, the shares of the
oracle's and the bound's savings), with the commands and the commit that made them.

Usage: python tools/results.py [--out-root out] [--routes gothenburg_commute hilly_cd ...]
                               [--output docs/results.md]
Run on a built tree (source install/setup.bash) after `commute` of each route into
out/<route> (`make run` writes out/gothenburg_commute). The reports of those folders are
written again on the way (the same report.md and report.csv, from the same bags).
"""

import argparse
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# the rows of the comparison table: the calibrated plans, the preview ECMS, the baseline and the yardsticks
ROWS = ('soc_ref_detailed', 'soc_ref_detailed_cal', 'soc_ref_simplified_cal', 'cost_to_go_cal',
        'soc_ref_detailed_preview', 'cdcs', 'constant_lambda_oracle', 'hindsight_bound_replay', 'hindsight_bound')


def build_parser():
    parser = argparse.ArgumentParser(prog='results', description=__doc__.split('\n\n')[0].replace('\n', ' '))
    parser.add_argument('--out-root', default=str(ROOT / 'out'), help='folder holding one commute output per route')
    parser.add_argument('--routes', nargs='*', help='route folders under --out-root (default: every one with a report)')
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


def route_rows(out_dir):
    """(route, trips in the table, {strategy: (fuel at x_f vs CDCS %, oracle share %, bound share %)}, synthetic)."""
    from phev_bringup.report import change, read_manifest, report

    _, runs, table = report(out_dir)
    manifest = read_manifest(out_dir)
    cdcs = table.get('cdcs')
    rows = {}
    for strategy, row in table.items():
        saving = change(row['fuel_corrected_kg'], cdcs['fuel_corrected_kg']) if cdcs else math.nan
        rows[strategy] = (saving, row['oracle_share_fuel'], row['bound_share_fuel'])
    trips = sorted({r.trip for r in runs})
    in_table = table['cdcs']['runs'] if cdcs else 0
    return (manifest[0] if manifest else Path(out_dir).name), in_table, len(trips), rows, bool(manifest and manifest[2])


def main(argv=None):
    from phev_bringup.report import STRATEGY_LABELS
    from phev_core.errors import InputError

    args = build_parser().parse_args(argv)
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
    commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=ROOT, capture_output=True, text=True)
    dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no'], cwd=ROOT, capture_output=True,
                           text=True).stdout.strip()
    lines = ['# Results', '',
             f"Written by `python tools/results.py {' '.join(argv if argv is not None else sys.argv[1:])}` at "
             f"{commit.stdout.strip() or '?'}{' (with uncommitted changes)' if dirty else ''} from the reports of "
             f"{', '.join(f'`{shown(f)}`' for f in folders)}; each made by `commute --scenario bags/<route>/scenario.yaml "
             "--out out/<route>` (`make run` for gothenburg_commute). Do not edit: run the tool again.", '',
             "Every figure is the report's: fuel at x_f (charge-balanced) against CDCS and the shares of the "
             "constant-lambda oracle's and of the hindsight bound's fuel saving, over the trips every strategy "
             "completed within 0.005 of x_f (like for like; the report lists the trips left out and why). Plans are "
             "computed and calibrated on each route's training trips only; these are its validation trips.", '']
    lines += ['## Fuel at x_f against CDCS', '',
              '| strategy | ' + ' | '.join(f"{route}{' (SYNTHETIC)' if synthetic else ''}, {n} of {total} trips"
                                          for route, n, total, _, synthetic in results) + ' |',
              '|---|' + '---|' * len(results)]
    for strategy in ROWS:
        lines.append(f"| {STRATEGY_LABELS[strategy]} | " + ' | '.join(
            cell(rows[strategy][0]) if strategy in rows else '-' for _, _, _, rows, _ in results) + ' |')
    for title, index in (("Share of the constant-lambda oracle's saving", 1), ("Share of the hindsight bound's saving",
                                                                               2)):
        lines += ['', f'## {title}', '',
                  '| strategy | ' + ' | '.join(route for route, *_ in results) + ' |', '|---|' + '---|' * len(results)]
        for strategy in ROWS:
            if strategy == 'cdcs':
                continue
            lines.append(f"| {STRATEGY_LABELS[strategy]} | " + ' | '.join(
                cell(rows[strategy][index], unit='share') if strategy in rows else '-'
                for _, _, _, rows, _ in results) + ' |')
    lines += ['', "Why the ECMS with a preview (`soc_ref_detailed_preview`): docs/decomposition.md measures what each "
              "freedom of the bound is worth; the engine decision's foresight is most of the gap.", '']
    output = Path(args.output)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text('\n'.join(lines))
    print(f"results: {output} written")
    return 0


if __name__ == '__main__':
    sys.exit(main())
