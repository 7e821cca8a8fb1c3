"""import_trip: turn a CSV trip log into a rosbag2 MCAP trip bag (/vehicle/twist, /gps/fix)."""

import argparse
import dataclasses
import sys

from phev_core.errors import InputError
from phev_core.trip import PLAUSIBLE
from phev_core.trip_bag import write_trip_bag
from phev_core.trip_csv import ALTITUDE_UNITS, MOTIVES_LAYOUT, SPEED_UNITS, TIME_UNITS, CsvLayout, read_trip_csv
from phev_core.arguments import positive_float

IMPORTER_VERSION = '1'


def build_parser():
    layout = MOTIVES_LAYOUT
    parser = argparse.ArgumentParser(
        prog='import_trip',
        description=('Import a CSV trip log into a rosbag2 MCAP trip bag: speed on /vehicle/twist '
                     '(geometry_msgs/TwistStamped) and GPS position and altitude on /gps/fix '
                     '(sensor_msgs/NavSatFix), stamped with the log time. The defaults read the '
                     'MOTIVES-LAB format (data/motives). Every cell is checked; the bag is written '
                     'to a temporary directory and moved into place only when complete.'))
    parser.add_argument('csv', help='CSV trip log')
    parser.add_argument('-o', '--output', required=True, help='bag directory to create')
    parser.add_argument('--name', help='trip name stored in the bag (default: the CSV file stem)')
    parser.add_argument('--force', action='store_true', help='replace an existing bag')
    columns = parser.add_argument_group('columns and units (default: MOTIVES-LAB format)')
    columns.add_argument('--time-col', default=layout.time, help='time since trip start (default %(default)s)')
    columns.add_argument('--time-unit', default=layout.time_unit, choices=sorted(TIME_UNITS))
    columns.add_argument('--speed-col', default=layout.speed, help='vehicle speed (default %(default)s)')
    columns.add_argument('--speed-unit', default=layout.speed_unit, choices=sorted(SPEED_UNITS))
    columns.add_argument('--lat-col', default=layout.latitude, help='latitude, degrees (default %(default)s)')
    columns.add_argument('--lon-col', default=layout.longitude, help='longitude, degrees (default %(default)s)')
    columns.add_argument('--alt-col', default=layout.altitude, help='GPS altitude (default %(default)s)')
    columns.add_argument('--alt-unit', default=layout.altitude_unit, choices=sorted(ALTITUDE_UNITS))
    stamps = parser.add_argument_group('time stamps')
    stamps.add_argument('--start-time', default='auto',
                        help="wall-clock time of the first row: 'auto' (from a '# ... logged start "
                             "YYYY-MM-DD HH:MM:SS' comment), 'none' (unknown: stamps start at 0), "
                             "or an ISO date and time (default %(default)s)")
    stamps.add_argument('--utc-offset', default=layout.utc_offset,
                        help='time zone of start times without an offset (default %(default)s, '
                             'China Standard Time of the MOTIVES logs)')
    checks = parser.add_argument_group('plausibility (the log is refused, naming what it found, beyond these)')
    checks.add_argument('--max-gap', type=positive_float, default=PLAUSIBLE.max_sample_interval_s, metavar='S',
                        help='longest interval between samples (default %(default)s s)')
    checks.add_argument('--distance-tolerance', type=positive_float, default=PLAUSIBLE.distance_tolerance,
                        metavar='FRACTION',
                        help='speed-integrated vs GPS distance (default %(default)s)')
    checks.add_argument('--max-duration', type=positive_float, default=PLAUSIBLE.max_duration_s / 3600.0, metavar='H',
                        help='longest trip (default %(default)s h)')
    checks.add_argument('--no-plausibility-check', action='store_true',
                        help='import a log that fails these checks anyway')
    parser.add_argument('--provenance', action='append', default=[], metavar='KEY=VALUE',
                        help='extra custom_data for metadata.yaml (repeatable)')
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        layout = CsvLayout(time=args.time_col, time_unit=args.time_unit, speed=args.speed_col,
                           speed_unit=args.speed_unit, latitude=args.lat_col, longitude=args.lon_col,
                           altitude=args.alt_col, altitude_unit=args.alt_unit, utc_offset=args.utc_offset)
        custom = {'phev.importer': f'phev_core/import_trip {IMPORTER_VERSION}'}
        for item in args.provenance:
            key, sep, value = item.partition('=')
            if not sep or not key:
                raise InputError('--provenance', 'KEY=VALUE', item, "expected KEY=VALUE")
            custom[key] = value
        limits = None if args.no_plausibility_check else dataclasses.replace(
            PLAUSIBLE, max_sample_interval_s=args.max_gap, distance_tolerance=args.distance_tolerance,
            max_duration_s=args.max_duration * 3600.0)
        trip = read_trip_csv(args.csv, layout=layout, name=args.name, start_time=args.start_time, plausibility=limits)
        write_trip_bag(trip, args.output, custom_data=custom, force=args.force)
    except InputError as error:
        print(f"import_trip: error: {error}", file=sys.stderr)
        return 2
    print(f"{args.output}: {trip.name}, {len(trip.time_s)} samples, {trip.length_m / 1000:.2f} km, "
          f"{trip.duration_s / 60:.1f} min")
    return 0


if __name__ == '__main__':
    sys.exit(main())
