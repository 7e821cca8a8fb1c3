"""make bench: every benchmark of the project in one table (figure, value, budget from
docs/architecture.md, "Performance budgets"; in-run baseline), with the machine it ran on,
written to docs/benchmarks.md. With --repeat N every benchmark runs N times and a figure
shows the value of each run (the spread); a benchmark that fails fails the command."""

import argparse
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_ecms  # noqa: E402
import bench_engines  # noqa: E402
import bench_planner  # noqa: E402
import bench_plant  # noqa: E402
from table import print_table  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
MODULES = (bench_plant, bench_planner, bench_ecms, bench_engines)


def merged(runs):
    """One row per figure: the values of the runs side by side ('a | b | c'), the budget and
    the baselines likewise where they differ."""
    rows = []
    for index, row in enumerate(runs[0]):
        same = [run[index] if index < len(run) and run[index][0] == row[0] else (row[0], '?', row[2], '?')
                for run in runs]
        cells = [row[0]]
        for column in (1, 2, 3):
            values = [str(r[column]) for r in same]
            cells.append(values[0] if len(set(values)) == 1 else ' | '.join(values))
        rows.append(tuple(cells))
    return rows


def markdown(rows, header, repeat):
    lines = ["# Benchmarks", '',
             f"Written by `make bench` (`python bench/all.py --repeat {repeat}`); do not edit by hand. "
             f"{header}", '',
             '| figure | value | budget | baseline (same run) |', '|---|---|---|---|']
    lines += ['| ' + ' | '.join(str(cell).replace('|', '\\|') for cell in row) + ' |' for row in rows]
    return '\n'.join(lines) + '\n'


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='shorter runs')
    parser.add_argument('--repeat', type=int, default=1, choices=range(1, 11), metavar='N',
                        help='run every benchmark N times and show each value (default %(default)s)')
    parser.add_argument('--write', metavar='MARKDOWN', default=None,
                        help='also write the table to this file (make bench: docs/benchmarks.md)')
    args = parser.parse_args()
    load_before = os.getloadavg()
    started = time.monotonic()
    runs = []
    for repeat in range(args.repeat):
        rows = []
        for module in MODULES:
            print(f"running {module.__name__} ({repeat + 1} of {args.repeat}) ...", file=sys.stderr, flush=True)
            rows += module.collect(args.quick)
        runs.append(rows)
    rows = merged(runs)
    cpu = next((line.split(':', 1)[1].strip() for line in open('/proc/cpuinfo') if line.startswith('model name')),
               platform.processor())
    from phev_core.provenance import source_version

    header = (f"Machine: {cpu}, {os.cpu_count()} cores, Python {platform.python_version()}; "
              f"commit {source_version(ROOT)}, "
              f"{time.strftime('%Y-%m-%d %H:%M %Z')}; load average {load_before[0]:.2f} before, "
              f"{os.getloadavg()[0]:.2f} after; {args.repeat} run(s){' (--quick)' if args.quick else ''}, "
              f"{time.monotonic() - started:.0f} s.")
    print(header)
    print_table(rows)
    if args.write:
        Path(args.write).write_text(markdown(rows, header, args.repeat))
        print(f"written: {args.write}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
