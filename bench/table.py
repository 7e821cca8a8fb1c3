"""One table for every benchmark: figure, value, budget (DESIGN.md), in-run baseline."""


def print_table(rows):
    widths = [max(len(str(row[i])) for row in rows + [('figure', 'value', 'budget', 'baseline (same run)')])
              for i in range(4)]
    header = ('figure', 'value', 'budget', 'baseline (same run)')
    for row in [header] + list(rows):
        print('  '.join(str(cell).ljust(width) for cell, width in zip(row, widths)).rstrip())
