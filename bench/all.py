"""make bench: every benchmark of the project in one table (figure, value, budget from
docs/architecture.md, "Performance budgets"; in-run baseline), with the machine it ran on."""

import argparse
import os
import platform
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_ecms  # noqa: E402
import bench_engines  # noqa: E402
import bench_planner  # noqa: E402
import bench_plant  # noqa: E402
from table import print_table  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='shorter runs')
    quick = parser.parse_args().quick
    rows = []
    for module in (bench_plant, bench_planner, bench_ecms, bench_engines):
        print(f"running {module.__name__} ...", file=sys.stderr, flush=True)
        rows += module.collect(quick)
    cpu = next((line.split(':', 1)[1].strip() for line in open('/proc/cpuinfo') if line.startswith('model name')),
               platform.processor())
    print(f"machine: {cpu}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print_table(rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
