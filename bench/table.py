"""One table for every benchmark: figure, value, budget (docs/architecture.md, "Performance
budgets"), in-run baseline."""


def print_table(rows):
    widths = [max(len(str(row[i])) for row in rows + [('figure', 'value', 'budget', 'baseline (same run)')])
              for i in range(4)]
    header = ('figure', 'value', 'budget', 'baseline (same run)')
    for row in [header] + list(rows):
        print('  '.join(str(cell).ljust(width) for cell, width in zip(row, widths)).rstrip())


def bench_main(docstring, collect):
    """main() of a benchmark script: --quick, then its rows as one table."""
    import argparse

    parser = argparse.ArgumentParser(description=docstring.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='shorter runs')
    print_table(collect(parser.parse_args().quick))
    return 0
