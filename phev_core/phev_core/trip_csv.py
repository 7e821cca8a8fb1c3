"""Read a trip from a CSV log: named columns, stated units, every cell checked.

The default layout is the one of the MOTIVES-LAB logs in data/motives (1 Hz,
``t_s, speed_kmh, latitude_deg, longitude_deg, altitude_m``, a first ``#`` comment
line with the logged start time in China Standard Time). Other loggers are read by
naming their columns and units.
"""

import csv
import datetime as dt
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from phev_core.errors import InputError
from phev_core.trip import PLAUSIBLE, Trip, check_plausible, validate_trip_samples

TIME_UNITS = {'s': 1.0, 'ms': 1e-3}
SPEED_UNITS = {'km/h': 1 / 3.6, 'm/s': 1.0, 'mph': 0.44704}
ALTITUDE_UNITS = {'m': 1.0, 'ft': 0.3048}

_START_COMMENT = re.compile(
    r'logged start (\d{4}-\d{2}-\d{2}[ T]\d{2}:\d{2}:\d{2}(?:\.\d+)?)')


@dataclass(frozen=True)
class CsvLayout:
    """Which columns hold what, and in which units."""

    time: str = 't_s'
    time_unit: str = 's'
    speed: str = 'speed_kmh'
    speed_unit: str = 'km/h'
    latitude: str = 'latitude_deg'
    longitude: str = 'longitude_deg'
    altitude: str = 'altitude_m'
    altitude_unit: str = 'm'
    # Time zone of a start time written in the file or given without an offset.
    utc_offset: str = '+08:00'

    def __post_init__(self):
        for key, unit, known in (('time_unit', self.time_unit, TIME_UNITS),
                                 ('speed_unit', self.speed_unit, SPEED_UNITS),
                                 ('altitude_unit', self.altitude_unit, ALTITUDE_UNITS)):
            if unit not in known:
                raise InputError('layout', key, unit, f"unknown unit; use one of {sorted(known)}")
        parse_utc_offset(self.utc_offset)


def parse_utc_offset(text):
    match = re.fullmatch(r'([+-])(\d{2}):(\d{2})', text)
    if not match:
        raise InputError('layout', 'utc_offset', text, "expected +HH:MM or -HH:MM")
    sign = 1 if match.group(1) == '+' else -1
    hours, minutes = int(match.group(2)), int(match.group(3))
    if hours > 14 or minutes > 59 or (hours == 14 and minutes):
        raise InputError('layout', 'utc_offset', text, "outside the time zones of the world, -14:00..+14:00")
    return dt.timezone(sign * dt.timedelta(hours=hours, minutes=minutes))


MOTIVES_LAYOUT = CsvLayout()


def parse_start_time(source, text, utc_offset):
    """ISO date and time (offset optional, else ``utc_offset``) -> ns since the epoch."""
    try:
        stamp = dt.datetime.fromisoformat(text)
    except ValueError:
        raise InputError(source, 'start_time', text,
                         "not an ISO date and time such as 2023-05-10T14:14:22.34") from None
    if stamp.tzinfo is None:
        stamp = stamp.replace(tzinfo=parse_utc_offset(utc_offset))
    epoch = dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)
    delta = stamp - epoch
    return (delta.days * 86400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1000


def _cells(path, rows):
    """The cells of each (line number, line) row; a cell beyond the csv module's field limit
    (128 KiB: no number is that long) is an InputError naming its line."""
    reader = csv.reader(line for _, line in rows)
    for number, _ in rows:
        try:
            cells = next(reader)
        except StopIteration:          # a quoted cell ran over several lines
            return
        except csv.Error as error:
            raise InputError(path, 'row', f"line {number}", f"cannot be read: {error}") from None
        yield cells


def read_trip_csv(path, layout=MOTIVES_LAYOUT, name=None, start_time='auto', plausibility=PLAUSIBLE):
    """Read and check one CSV trip log.

    start_time: 'auto' takes it from a ``# ... logged start YYYY-MM-DD HH:MM:SS`` comment
    (an error if there is none or it is incomplete), 'none' leaves it unknown, anything
    else is an ISO date and time.
    """
    path = Path(path)
    try:
        # utf-8-sig: a leading byte-order mark (spreadsheet exports write one) is dropped,
        # so that it cannot hide the comment line with the start time or the first column
        text = path.read_text(encoding='utf-8-sig')
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(path, 'file', str(path), f"cannot be read: {error}") from None
    lines = text.splitlines()
    comments = [(number, line) for number, line in enumerate(lines, 1) if line.startswith('#')]
    data = [(number, line) for number, line in enumerate(lines, 1)
            if line.strip() and not line.startswith('#')]
    if not data:
        raise InputError(path, 'header', '', "empty file: no header line and no data rows")
    header_number, header_line = data[0]
    try:
        header = [column.strip() for column in next(csv.reader([header_line]))]
    except csv.Error as error:             # a cell beyond the csv module's field limit (128 KiB)
        raise InputError(path, 'header', header_line[:60] + '...', f"cannot be read on line {header_number}: "
                                                                   f"{error}") from None
    rows = data[1:]
    if not rows:
        raise InputError(path, 'rows', 0, f"no data rows after the header on line {header_number}")

    fields = {'time_s': layout.time, 'speed_mps': layout.speed, 'latitude_deg': layout.latitude,
              'longitude_deg': layout.longitude, 'altitude_m': layout.altitude}
    for column in fields.values():
        if column not in header:
            raise InputError(path, column, header_line, "column missing from the header")
        places = [i + 1 for i, name in enumerate(header) if name == column]
        if len(places) > 1:
            raise InputError(path, column, header_line, f"column named {len(places)} times in the header "
                             f"(columns {', '.join(map(str, places))}): which one is meant is not known")
    index = {field: header.index(column) for field, column in fields.items()}

    raw = {field: np.empty(len(rows)) for field in fields}
    line_numbers = np.array([number for number, _ in rows])
    for row_index, (number, cells) in enumerate(zip(line_numbers, _cells(path, rows))):
        for field, column_index in index.items():
            if column_index >= len(cells):
                raise InputError(path, fields[field], '', f"cell missing on line {number}")
            cell = cells[column_index].strip()
            try:
                raw[field][row_index] = float(cell)
            except ValueError:
                raise InputError(path, fields[field], cell, f"not a number on line {number}") from None

    units = {'time_s': (layout.time_unit, TIME_UNITS[layout.time_unit]),
             'speed_mps': (layout.speed_unit, SPEED_UNITS[layout.speed_unit]),
             'altitude_m': (layout.altitude_unit, ALTITUDE_UNITS[layout.altitude_unit])}
    validate_trip_samples(path, raw, labels=fields, units=units,
                          where=lambda i: f"line {line_numbers[i]}")

    if start_time == 'auto':
        start_ns = _start_time_from_comments(path, comments, layout.utc_offset)
    elif start_time == 'none':
        start_ns = None
    else:
        start_ns = parse_start_time(path, start_time, layout.utc_offset)

    return check_plausible(Trip(
        name=name or path.stem,
        time_s=raw['time_s'] * units['time_s'][1],
        speed_mps=raw['speed_mps'] * units['speed_mps'][1],
        latitude_deg=raw['latitude_deg'],
        longitude_deg=raw['longitude_deg'],
        altitude_m=raw['altitude_m'] * units['altitude_m'][1],
        start_time_ns=start_ns,
        source=str(path),
    ), plausibility)


def _start_time_from_comments(path, comments, utc_offset):
    for number, line in comments:
        match = _START_COMMENT.search(line)
        if match:
            return parse_start_time(path, match.group(1), utc_offset)
    found = comments[0][1] if comments else '(no comment line)'
    raise InputError(path, 'start_time', found,
                     "no complete 'logged start YYYY-MM-DD HH:MM:SS' in the comment lines; "
                     "give --start-time ISO or --start-time none")
