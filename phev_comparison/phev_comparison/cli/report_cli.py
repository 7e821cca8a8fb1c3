"""report: the comparison table (the paper's Table 3 and more), report.md, a CSV and
figures from the run bags of a commute output directory."""

import argparse
import sys

from phev_comparison.report import report
from phev_core.errors import InputError


def main(argv=None):
    parser = argparse.ArgumentParser(prog='report', description=__doc__.replace('\n', ' '))
    parser.add_argument('out_dir', help='output directory of `commute` (holds runs/)')
    args = parser.parse_args(argv)
    try:
        text, runs, _ = report(args.out_dir)
    except InputError as error:
        print(f"report: error: {error}", file=sys.stderr)
        return 2
    print(text)
    for run in runs:
        if not run.complete:
            print(f"run {run.name}: FAILED ({run.problem})")
    return 0


if __name__ == '__main__':
    sys.exit(main())
