"""Calibrate the synthetic generator's driving styles (phev_core.synthetic.DRIVING_STYLES) on
the real logs: per road class (urban / rural / motorway by speed, as the EU real-driving test
splits a trip), match the synthetic trips' acceleration spread and tails, RPA, stops per km
and idle share to the real bags' (the 16 MOTIVES trips in bags/).

The synthetic side is the Gothenburg commute plus a set of fleet commuter routes
(phev_fleet.commuters), a few trips each with fixed seeds (common random numbers, so a
parameter step is compared on the same draws). A coordinate search in multiplicative steps
minimises the sum of squared relative errors; it prints the comparison table before and
after and the styles to put into DRIVING_STYLES.

    python tools/calibrate_generator.py [--routes 12] [--trips 2] [--rounds 3]
"""

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from phev_core.synthetic import DRIVING_STYLES, comparison_table, driving_statistics, load_route_description, \
    real_trips, synthetic_trip
from phev_fleet.commuters import make_commuter

ROOT = Path(__file__).resolve().parents[1]
# (road class, statistic, weight): what is matched
TARGETS = [(road, key, 1.0) for road in ('urban', 'rural', 'motorway')
           for key in ('accel_std_mps2', 'accel_p95_mps2', 'decel_p05_mps2', 'rpa_mps2')] + [
    ('urban', 'stops_per_km', 1.0), ('urban', 'idle_share', 1.0)]
# (road, field, low, high): the parameters searched
PARAMETERS = [('urban', 'noise_std_mps', 0.2, 4.0), ('urban', 'noise_tau_s', 2.0, 60.0),
              ('urban', 'accel_max_mps2', 1.0, 3.5), ('urban', 'decel_max_mps2', 1.2, 4.0),
              ('urban', 'gap_s', 0.8, 6.0), ('urban', 'wait_scale', 0.5, 3.0),
              ('urban', 'traffic_stops_per_km', 0.0, 3.0),
              ('rural', 'noise_std_mps', 0.2, 4.0), ('rural', 'noise_tau_s', 2.0, 60.0),
              ('rural', 'accel_max_mps2', 1.0, 3.5), ('rural', 'gap_s', 0.8, 6.0),
              ('motorway', 'noise_std_mps', 0.2, 4.0), ('motorway', 'noise_tau_s', 2.0, 60.0),
              ('motorway', 'gap_s', 0.8, 6.0)]


def routes(count):
    found = [load_route_description(ROOT / 'phev_core' / 'config' / 'gothenburg_commute.yaml')]
    return found + [make_commuter(7, index).route for index in range(count)]


def drive_all(route_list, trips, styles):
    departures = ('free', 'dense', 'queue')
    return [synthetic_trip(route, 11, index, departures[index % 3], styles)[0]
            for route in route_list for index in range(trips)]


def error(synthetic, real_stats):
    total = 0.0
    for road, key, weight in TARGETS:
        value, target = driving_statistics(synthetic, road)[key], real_stats[road][key]
        total += weight * ((value - target) / abs(target)) ** 2
    return total


def main(argv=None):
    parser = argparse.ArgumentParser(prog='calibrate_generator', description=__doc__.split('\n\n')[0])
    parser.add_argument('--routes', type=int, default=12, help='fleet commuter routes besides Gothenburg')
    parser.add_argument('--trips', type=int, default=2, help='trips per route')
    parser.add_argument('--rounds', type=int, default=3, help='coordinate-search rounds')
    parser.add_argument('--bags', default=str(ROOT / 'bags'), help='folder of the real trip bags')
    args = parser.parse_args(argv)
    real = real_trips(Path(args.bags))
    if not real:
        print(f"calibrate_generator: error: no real trip bags under {args.bags}", file=sys.stderr)
        return 2
    real_stats = {road: driving_statistics(real, road) for road in ('urban', 'rural', 'motorway')}
    route_list = routes(args.routes)
    styles = dict(DRIVING_STYLES)
    started = time.monotonic()
    best = error(drive_all(route_list, args.trips, styles), real_stats)
    print(f"start: error {best:.4f} ({time.monotonic() - started:.1f} s per evaluation)", flush=True)
    step = 1.4
    for round_index in range(args.rounds):
        for road, field, low, high in PARAMETERS:
            for direction in (step, 1.0 / step):
                current = getattr(styles[road], field)
                value = min(max(current * direction if current > 0 else 0.2, low), high)
                if value == current:
                    continue
                trial = dict(styles, **{road: dataclasses.replace(styles[road], **{field: value})})
                trial_error = error(drive_all(route_list, args.trips, trial), real_stats)
                if trial_error < best:
                    best, styles = trial_error, trial
                    print(f"round {round_index + 1}: {road}.{field} {current:.3g} -> {value:.3g}: error {best:.4f}",
                          flush=True)
                    break
        step = 1.0 + (step - 1.0) / 2.0
    print(f"\nerror {best:.4f} after {time.monotonic() - started:.0f} s\n")
    print(comparison_table([('real', real), ('calibrated', drive_all(route_list, args.trips, styles))]))
    print('\nDRIVING_STYLES = {')
    for road, style in styles.items():
        values = ', '.join(f'{getattr(style, f.name):.3g}' for f in dataclasses.fields(style))
        print(f"    '{road}': DrivingStyle({values}),")
    print('}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
