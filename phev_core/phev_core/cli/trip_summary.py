"""trip_summary: one line per trip bag under a directory, grouped by scenario (route)."""

import argparse
import sys
from pathlib import Path

from phev_core.errors import InputError
from phev_core.scenario import find_scenarios, load_scenario
from phev_core.trip_bag import read_trip_bag


def build_parser():
    parser = argparse.ArgumentParser(
        prog='trip_summary',
        description=('Summarise the trip bags of every route (each folder with a scenario.yaml) '
                     'under BAGS_DIR: length, duration, top speed, altitude range, and the '
                     "scenario's training/validation split and SoC window."))
    parser.add_argument('bags_dir', nargs='?', default='bags', help='directory of route folders (default %(default)s)')
    return parser


def main(argv=None):
    try:
        return summarise(build_parser().parse_args(argv))
    except BrokenPipeError:  # output piped into head & co.: stop quietly
        sys.stderr.close()
        return 0


def summarise(args):
    scenarios = find_scenarios(args.bags_dir)
    if not scenarios:
        print(f"trip_summary: error: {args.bags_dir}: no scenario.yaml found in any route folder",
              file=sys.stderr)
        return 2
    failures = 0
    for path in scenarios:
        try:
            scenario = load_scenario(path)
        except InputError as error:
            print(f"trip_summary: error: {error}", file=sys.stderr)
            failures += 1
            continue
        label = ' (SYNTHETIC)' if scenario.synthetic else ''
        print(f"\n{scenario.route_id}{label}: {scenario.description}")
        print(f"  SoC window {scenario.initial_soc:.2f} -> {scenario.final_soc:.2f}; "
              f"{len(scenario.training)} training, {len(scenario.validation)} validation trips")
        width = max([len('trip')] + [len(Path(bag).name) for bag in scenario.trips]) + 2   # names stay apart
        print(f"  {'trip':<{width}}{'set':<12}{'length km':>10}{'duration min':>14}{'max km/h':>10}"
              f"{'altitude m':>14}")
        training = set(scenario.training)
        for bag in scenario.trips:
            try:
                trip = read_trip_bag(bag)
            except InputError as error:
                print(f"trip_summary: error: {error}", file=sys.stderr)
                failures += 1
                continue
            role = 'training' if bag in training else 'validation'
            altitude = f"{trip.altitude_m.min():.0f}-{trip.altitude_m.max():.0f}"
            print(f"  {trip.name:<{width}}{role:<12}{trip.length_m / 1000:>10.2f}{trip.duration_s / 60:>14.1f}"
                  f"{trip.speed_mps.max() * 3.6:>10.1f}{altitude:>14}")
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
