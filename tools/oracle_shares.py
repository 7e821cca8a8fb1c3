"""Per trip and per route, every strategy of commute reports against CDCS and the
constant-lambda oracle, over every validation trip (the report's own table takes only the
trips every strategy landed on): fuel at x_f vs CDCS, share of the oracle's saving, final
SoC with L (within 0.005 of x_f) or x (outside), the route's share (sum of savings over
the sum of the oracle's) and each strategy's fuel at x_f summed over the trips (the paper
compares its strategies on such sums, Table 3).

Usage: python tools/oracle_shares.py OUT_DIR [OUT_DIR ...]   (folders written by commute)
"""

import csv
import sys
from pathlib import Path

YARDSTICKS = ('cdcs', 'constant_lambda_oracle', 'hindsight_bound')


def main(folders):
    if not folders:
        print(__doc__)
        return 2
    for folder in folders:
        path = Path(folder) / 'report.csv'
        if not path.is_file():
            print(f"oracle_shares: error: {path}: no report.csv (run commute first)", file=sys.stderr)
            return 2
        by_trip = {}
        for row in csv.DictReader(path.open()):
            by_trip.setdefault(row['trip'], {})[row['strategy']] = row
        strategies = sorted({s for runs in by_trip.values() for s in runs} - set(YARDSTICKS))
        print(f"{folder}\n  {'trip':12s} " + ' '.join(f'{s[:22]:>22}' for s in strategies) + '   oracle    bound')
        totals = {s: [0.0, 0.0] for s in strategies}
        fuel_sums = {s: 0.0 for s in strategies}
        for trip, runs in sorted(by_trip.items()):
            if 'cdcs' not in runs or 'constant_lambda_oracle' not in runs:
                continue
            cdcs = float(runs['cdcs']['fuel_corrected_kg'])
            oracle = float(runs['constant_lambda_oracle']['fuel_corrected_kg'])
            bound = float(runs['hindsight_bound']['fuel_corrected_kg']) if 'hindsight_bound' in runs else float('nan')
            cells = []
            for strategy in strategies:
                run = runs.get(strategy)
                if run is None or run['complete'] != 'True':
                    cells.append(f"{'-':>22}")
                    continue
                fuel, soc, target = float(run['fuel_corrected_kg']), float(run['final_soc']), float(run['final_soc_target'])
                share = (cdcs - fuel) / (cdcs - oracle) * 100.0 if cdcs > oracle else float('nan')
                totals[strategy][0] += cdcs - fuel
                totals[strategy][1] += cdcs - oracle
                fuel_sums[strategy] += fuel
                mark = 'L' if abs(soc - target) <= 0.005 else 'x'
                cells.append(f"{(fuel / cdcs - 1) * 100:+5.1f}% {share:4.0f}% {mark}{soc:.3f}".rjust(22))
            print(f"  {trip:12s} " + ' '.join(cells) + f"  {(oracle / cdcs - 1) * 100:+6.1f}% {(bound / cdcs - 1) * 100:+6.1f}%")
        print('  route share of the oracle saving: ' + ', '.join(
            f"{s} {t[0] / t[1] * 100:.0f} %" for s, t in totals.items() if t[1] > 0))
        print('  fuel at x_f summed over these trips: ' + ', '.join(f"{s} {kg:.4f} kg" for s, kg in fuel_sums.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
