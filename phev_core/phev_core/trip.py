"""A logged trip: time, speed and GPS position/altitude, with distance from speed.

Trips are the input of everything downstream: the planner fits its route model to
several of them (paper Sec. 4) and the plant simulator replays one as the driver's
speed reference (Sec. 5). Distance along the route is integrated from speed
(trapezoidal rule), not taken from GPS: wheel speed is what a car logs reliably.
"""

from dataclasses import dataclass, field

import numpy as np

from phev_core.errors import InputError

# A passenger car on public roads: anything faster than this is a logging error.
MAX_PLAUSIBLE_SPEED_MPS = 70.0
# Lowest and highest land on earth, with margin for GPS altitude error.
ALTITUDE_RANGE_M = (-500.0, 9000.0)


def check_finite(source, field_name, values, where):
    """Raise InputError at the first NaN or infinite sample; ``where(i)`` names sample i."""
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        i = int(bad[0])
        raise InputError(source, field_name, float(values[i]), f"not a finite number at {where(i)}")


def check_range(source, field_name, values, low, high, where, unit='', scale=1.0):
    """Raise InputError at the first sample outside [low, high] (given in SI units).

    ``values`` are in the source's unit and ``scale`` converts them to SI, so the
    message shows the value as the user wrote it and the limit in both units.
    """
    si = values * scale
    bad = np.flatnonzero((si < low) | (si > high))
    if bad.size:
        i = int(bad[0])
        limits = f"[{low / scale:g}, {high / scale:g}] {unit}".rstrip()
        raise InputError(source, field_name, float(values[i]),
                         f"outside the plausible range {limits} at {where(i)}")


def check_strictly_increasing(source, field_name, values, where):
    """Raise InputError where time repeats or goes backwards."""
    steps = np.diff(values)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = 'repeats' if steps[i - 1] == 0 else 'goes backwards'
        raise InputError(source, field_name, float(values[i]),
                         f"time {what} at {where(i)} (previous sample: {float(values[i - 1])!r})")


@dataclass(frozen=True)
class Trip:
    """One logged trip, sampled at the logger's times (not necessarily uniform).

    time_s is seconds since the first sample; start_time_ns is the wall-clock time of
    that sample in ns since the Unix epoch, or None when the log does not say.
    """

    name: str
    time_s: np.ndarray
    speed_mps: np.ndarray
    latitude_deg: np.ndarray
    longitude_deg: np.ndarray
    altitude_m: np.ndarray
    start_time_ns: int | None = None
    source: str = ''
    distance_m: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        arrays = {}
        for name in ('time_s', 'speed_mps', 'latitude_deg', 'longitude_deg', 'altitude_m'):
            arrays[name] = np.asarray(getattr(self, name), dtype=float)
            object.__setattr__(self, name, arrays[name])
        validate_trip_samples(self.source or self.name, arrays)
        object.__setattr__(self, 'time_s', arrays['time_s'] - arrays['time_s'][0])
        for array in arrays.values():
            array.setflags(write=False)
        distance = np.concatenate(
            ([0.0], np.cumsum(0.5 * (self.speed_mps[1:] + self.speed_mps[:-1]) * np.diff(self.time_s))))
        distance.setflags(write=False)
        object.__setattr__(self, 'distance_m', distance)

    @property
    def length_m(self):
        return float(self.distance_m[-1])

    @property
    def duration_s(self):
        return float(self.time_s[-1])

    def stamps_ns(self):
        """Wall-clock stamps of the samples (from 0 when the start time is unknown)."""
        start = self.start_time_ns or 0
        return start + np.round(self.time_s * 1e9).astype(np.int64)


SI_UNITS = {'time_s': 's', 'speed_mps': 'm/s', 'latitude_deg': 'deg', 'longitude_deg': 'deg',
            'altitude_m': 'm'}


def validate_trip_samples(source, arrays, labels=None, where=None, units=None):
    """Check trip sample arrays; raise InputError naming source, field and value.

    ``arrays`` maps the Trip field names to arrays, in SI units (degrees for position)
    unless ``units`` maps a field to (unit name, factor to SI) for values as written
    in the source; ``labels`` maps fields to the names the user knows (CSV columns,
    topic fields) and ``where(i)`` names sample i ("line 12", "message 5").
    """
    labels = labels or {}
    units = units or {}
    where = where or (lambda i: f"sample {i}")
    lengths = {name: len(values) for name, values in arrays.items()}
    if len(set(lengths.values())) != 1:
        raise InputError(source, 'samples', lengths, 'fields have different numbers of samples')
    count = next(iter(lengths.values()))
    if count < 2:
        raise InputError(source, 'samples', count, 'a trip needs at least two samples')
    for name, values in arrays.items():
        check_finite(source, labels.get(name, name), values, where)
    check_strictly_increasing(source, labels.get('time_s', 'time_s'), arrays['time_s'], where)
    limits = {'speed_mps': (0.0, MAX_PLAUSIBLE_SPEED_MPS), 'latitude_deg': (-90.0, 90.0),
              'longitude_deg': (-180.0, 180.0), 'altitude_m': ALTITUDE_RANGE_M}
    for name, (low, high) in limits.items():
        unit, scale = units.get(name, (SI_UNITS[name], 1.0))
        check_range(source, labels.get(name, name), arrays[name], low, high, where, unit, scale)


def with_standstill(trip, position_m, duration_s, window_m=300.0, deceleration=1.5, acceleration=1.0):
    """The trip with an unexpected traffic jam (paper Sec. 6): at the slowest point within
    ``window_m`` of ``position_m`` the car brakes to a standstill (``deceleration``),
    stands for ``duration_s`` and accelerates back to the logged speed (``acceleration``),
    then the log continues, shifted in time. The ramps add v^2 (1/2a + 1/2b) of distance
    (about 20 m from 5 m/s), which is why the slowest nearby point is chosen.

    Returns (new trip, time at which the standstill starts, distance where it happens).
    """
    near = np.flatnonzero(np.abs(trip.distance_m - position_m) <= window_m)
    if position_m < 0 or position_m > trip.length_m or not near.size:
        raise InputError(trip.source or trip.name, 'disturbance position_m', position_m,
                         f"not on the trip (0 to {trip.length_m:.0f} m)")
    i = int(near[np.argmin(trip.speed_mps[near])])
    v = float(trip.speed_mps[i])
    t0 = float(trip.time_s[i])
    brake = np.arange(1.0, v / deceleration, 1.0)
    launch = np.arange(1.0, v / acceleration, 1.0)
    stop_start = t0 + (v / deceleration if v > 0 else 0.0)
    inserted_time = np.concatenate((t0 + brake, [stop_start, stop_start + duration_s],
                                    stop_start + duration_s + launch))
    inserted_speed = np.concatenate((v - deceleration * brake, [0.0, 0.0], acceleration * launch))
    shift = (stop_start + duration_s + v / acceleration) - t0
    time = np.concatenate((trip.time_s[:i + 1], inserted_time, trip.time_s[i + 1:] + shift))
    speed = np.concatenate((trip.speed_mps[:i + 1], inserted_speed, trip.speed_mps[i + 1:]))
    keep = np.concatenate(([True], np.diff(time) > 1e-6))        # drop coincident samples at v = 0
    hold = lambda values: np.concatenate((values[:i + 1], np.full(len(inserted_time), values[i]), values[i + 1:]))[keep]
    jammed = Trip(trip.name, time[keep], speed[keep], hold(trip.latitude_deg), hold(trip.longitude_deg),
                  hold(trip.altitude_m), trip.start_time_ns, trip.source)
    return jammed, stop_start, float(trip.distance_m[i])


def with_jam(trip, position_m, duration_s, aux_power_w):
    """``with_standstill`` as the plant runs it: (new trip, the jam as (start s, end s,
    position m), the extra auxiliary load as PlantConfig.extra_aux (start s, end s, W))."""
    jammed, start, position = with_standstill(trip, position_m, duration_s)
    return jammed, (start, start + duration_s, position), (start, start + duration_s, aux_power_w)


def trip_segment(trip, duration_s):
    """The first ``duration_s`` seconds of a trip (the whole trip for 0)."""
    if duration_s <= 0 or duration_s >= trip.duration_s:
        return trip
    keep = trip.time_s <= duration_s
    return Trip(trip.name, trip.time_s[keep], trip.speed_mps[keep], trip.latitude_deg[keep],
                trip.longitude_deg[keep], trip.altitude_m[keep], trip.start_time_ns, trip.source)


EARTH_RADIUS_M = 6371e3


def haversine_m(lat1, lon1, lat2, lon2):
    """Great-circle distance in m between points in degrees (floats or arrays)."""
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dp, dl = p2 - p1, np.radians(np.asarray(lon2) - np.asarray(lon1))
    a = np.sin(dp / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return 2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(a))


@dataclass(frozen=True)
class Plausibility:
    """Limits a logged trip must meet to be trained on or driven (each check names what
    it found). The real MOTIVES logs: 1 s samples, speed-integrated distance 1.3-1.5 %
    shorter than the GPS path, |dv/dt| <= 3.7 m/s^2; the synthetic Gothenburg route's
    GPS polyline is a simplified geometry, 13 % shorter than its driven length."""

    max_sample_interval_s: float = 5.0
    distance_tolerance: float = 0.25        # |speed distance - GPS distance| <= this x GPS distance + slack
    distance_slack_m: float = 100.0         # GPS noise on short segments
    max_duration_s: float = 6 * 3600.0
    max_length_m: float = 500e3
    max_acceleration_mps2: float = 8.0      # implied by consecutive speeds, either sign


PLAUSIBLE = Plausibility()


def check_plausible(trip, limits=PLAUSIBLE, source=None):
    """InputError if the trip is implausible: a gap between samples (a lost hour, ms
    labelled as s), a speed-integrated distance that disagrees with the GPS path (m/s in a
    km/h column, a wrong time unit), an implied acceleration no car has, or a duration or
    length beyond a commute. ``limits`` None: no check. Returns the trip."""
    if limits is None:
        return trip
    source = source or trip.source or trip.name
    dt = np.diff(trip.time_s)
    k = int(np.argmax(dt))
    if dt[k] > limits.max_sample_interval_s:
        raise InputError(source, 'sample interval', round(float(dt[k]), 3),
                         f"s between samples at t = {trip.time_s[k]:.1f} s exceeds {limits.max_sample_interval_s:g} s "
                         "(a gap in the log, or a wrong time unit)")
    if trip.duration_s > limits.max_duration_s:
        raise InputError(source, 'duration', round(trip.duration_s / 3600.0, 2),
                         f"h exceeds {limits.max_duration_s / 3600.0:g} h for one trip")
    if trip.length_m > limits.max_length_m:
        raise InputError(source, 'length', round(trip.length_m / 1000.0, 1),
                         f"km exceeds {limits.max_length_m / 1000.0:g} km for one trip")
    acceleration = np.diff(trip.speed_mps) / dt
    a = int(np.argmax(np.abs(acceleration)))
    if abs(acceleration[a]) > limits.max_acceleration_mps2:
        raise InputError(source, 'acceleration', round(float(acceleration[a]), 2),
                         f"m/s^2 implied by the speeds at t = {trip.time_s[a]:.1f} s exceeds "
                         f"{limits.max_acceleration_mps2:g} m/s^2 (a wrong speed unit?)")
    gps = float(np.sum(haversine_m(trip.latitude_deg[:-1], trip.longitude_deg[:-1],
                                   trip.latitude_deg[1:], trip.longitude_deg[1:])))
    if abs(trip.length_m - gps) > limits.distance_tolerance * gps + limits.distance_slack_m:
        raise InputError(source, 'distance from speed', round(trip.length_m / 1000.0, 2),
                         f"km disagrees with the GPS path of {gps / 1000.0:.2f} km by more than "
                         f"{limits.distance_tolerance:.0%} (a wrong speed or time unit, or a gap)")
    return trip
