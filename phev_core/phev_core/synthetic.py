"""Synthetic commuter trips on a described route: SYNTHETIC data, always labelled so.

A seeded generator drives the route like a person would, at 10 Hz, and logs it like the
real loggers do (1 Hz speed, GPS position along the route's polyline, GPS altitude with
whole-metre resolution, a few metres of noise and an offset per trip):

- desired speed per section = limit x a per-trip driver factor (N(1, 0.04), within
  0.92..1.08) x a traffic factor by departure (free flow 1.0, dense 0.9); on "queue" days
  a 1.5-3.5 km stretch of the motorway crawls at 15-35 km/h;
- per kind of road (``DRIVING_STYLES``, calibrated on the real logs per road class, see
  ``tools/calibrate_generator.py``): an acceleration limit a (1 - v / 50 m/s) and a
  deceleration limit b (1 - v / 80 m/s), both falling with speed; the driver closes a speed
  gap in about ``gap_s`` and brakes in time for the next stop or lower limit; speed noise,
  an AR(1) process on the desired speed (its std and correlation time, clipped to 2.5 std,
  so the speed stays below limit x driver factor + 2.5 std); stops in traffic away from any
  feature (Poisson per km, U(2, 20) s each); a scale on the waiting times;
- traffic lights red with probability 0.45 for U(5, 45) s, junctions a stop with
  probability 0.5 for U(1, 6) s, roundabouts entered at 25 km/h and a stop with
  probability 0.25 for U(1, 4) s (times the road's wait scale).

``GENERATOR_VERSION`` goes into every bag's metadata with the seed.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from phev_core.errors import InputError, load_yaml_mapping
from phev_core.trip import Trip

GENERATOR_VERSION = '3'
ACCELERATION_SPEED_MPS = 50.0       # the acceleration limit falls as (1 - v / this)
DECELERATION_SPEED_MPS = 80.0       # the deceleration limit falls as (1 - v / this)
DRIVER_FACTOR = (1.0, 0.04, 0.92, 1.08)
STEP_S = 0.1
NOISE_CLIP = 2.5                    # the speed noise is clipped to this many of its std
MAX_TRIP_S = 6 * 3600.0             # a trip that takes longer is a generator fault


@dataclass(frozen=True)
class DrivingStyle:
    """How people drive on one kind of road (the section's ``road``)."""
    noise_std_mps: float        # AR(1) noise on the desired speed: spread ...
    noise_tau_s: float          # ... and correlation time
    accel_max_mps2: float       # acceleration limit at standstill; falls as (1 - v / ACCELERATION_SPEED_MPS)
    decel_max_mps2: float       # deceleration limit at standstill; falls as (1 - v / DECELERATION_SPEED_MPS)
    gap_s: float                # a person closes a speed gap in about this time
    wait_scale: float           # multiplies the stop durations at lights, junctions and roundabouts
    traffic_stops_per_km: float  # stops in traffic away from any feature (Poisson), U(2, 20) s each

    @property
    def noise_limit_mps(self):
        return NOISE_CLIP * self.noise_std_mps


# Calibrated on the real logs (data/motives, the 16 bags of bags/) per road class by
# ``python tools/calibrate_generator.py --routes 20 --trips 2 --rounds 4`` (its squared relative
# error over the matched statistics fell from 4.10 with version 2's styles to 0.13; the table
# it printed is in bags/README.md). Version 2 drove every road as (0.6, 20, 2.2, 2.6, 1.5, 1, 0).
DRIVING_STYLES = {
    'urban': DrivingStyle(1.01, 15.6, 1.31, 1.55, 1.24, 1.94, 0.277),
    'rural': DrivingStyle(1.16, 10.3, 1.51, 2.6, 0.8, 1.0, 0.0),
    'motorway': DrivingStyle(1.16, 10.3, 2.2, 2.6, 0.8, 1.0, 0.0),
}


@dataclass(frozen=True)
class Section:
    start_m: float
    length_m: float
    road: str
    limit_mps: float
    end_altitude_m: float
    lights: tuple
    junctions: tuple
    roundabouts: tuple


@dataclass(frozen=True)
class RouteDescription:
    name: str
    description: str
    sections: tuple
    start_altitude_m: float
    waypoints: np.ndarray

    @property
    def length_m(self):
        last = self.sections[-1]
        return last.start_m + last.length_m

    def section_at(self, position):
        for section in self.sections:
            if position < section.start_m + section.length_m:
                return section
        return self.sections[-1]

    def limit_at(self, position):
        return self.section_at(position).limit_mps

    def altitude_at(self, position):
        z = [0.0] + [s.start_m + s.length_m for s in self.sections]
        h = [self.start_altitude_m] + [s.end_altitude_m for s in self.sections]
        return np.interp(position, z, h)

    def lat_lon_at(self, position):
        points = self.waypoints
        legs = np.hypot(np.diff(points[:, 0]), np.diff(points[:, 1]) * math.cos(math.radians(points[0, 0])))
        along = np.concatenate(([0.0], np.cumsum(legs))) / legs.sum() * self.length_m
        return np.interp(position, along, points[:, 0]), np.interp(position, along, points[:, 1])


def load_route_description(path):
    path = Path(path)
    data = load_yaml_mapping(path, 'route description keys')
    sections, start = [], 0.0
    for index, entry in enumerate(data.get('sections') or []):
        key = f'sections[{index}]'
        for name in ('length_m', 'road', 'limit_kmh', 'altitude_m'):
            if name not in entry:
                raise InputError(path, f'{key}.{name}', None, 'required key missing')
        if entry['road'] not in DRIVING_STYLES:
            raise InputError(path, f'{key}.road', entry['road'], f"expected one of {', '.join(DRIVING_STYLES)}")
        if not 0 < entry['length_m'] < 1e6:
            raise InputError(path, f'{key}.length_m', entry['length_m'], 'expected a positive length')
        if not 5 <= entry['limit_kmh'] <= 130:
            raise InputError(path, f'{key}.limit_kmh', entry['limit_kmh'], 'expected a speed limit of 5..130 km/h')
        features = {}
        for kind in ('lights', 'junctions', 'roundabouts'):
            positions = tuple(float(p) for p in entry.get(kind, []))
            if any(not 0 <= p <= entry['length_m'] for p in positions):
                raise InputError(path, f'{key}.{kind}', list(positions), 'positions must lie within the section')
            features[kind] = tuple(start + p for p in positions)
        sections.append(Section(start, float(entry['length_m']), str(entry['road']), entry['limit_kmh'] / 3.6,
                                float(entry['altitude_m']), **features))
        start += entry['length_m']
    if not sections:
        raise InputError(path, 'sections', None, 'a route needs at least one section')
    waypoints = np.asarray(data.get('waypoints') or [], float)
    if waypoints.ndim != 2 or waypoints.shape[0] < 2 or waypoints.shape[1] != 2:
        raise InputError(path, 'waypoints', data.get('waypoints'), 'expected at least two [lat, lon] points')
    return RouteDescription(str(data.get('name', path.stem)), str(data.get('description', '')), tuple(sections),
                            float(data.get('start_altitude_m', sections[0].end_altitude_m)), waypoints)


def _events(route, rng, styles):
    """(position, target speed, stop seconds) of each feature on this trip."""
    events = []
    for section in route.sections:
        wait = styles[section.road].wait_scale
        for position in section.lights:
            red = rng.random() < 0.45
            events.append((position, 0.0 if red else None, wait * rng.uniform(5.0, 45.0) if red else 0.0))
        for position in section.junctions:
            stop = rng.random() < 0.5
            events.append((position, 0.0 if stop else 25 / 3.6, wait * rng.uniform(1.0, 6.0) if stop else 0.0))
        for position in section.roundabouts:
            stop = rng.random() < 0.25
            events.append((position, 0.0 if stop else 25 / 3.6, wait * rng.uniform(1.0, 4.0) if stop else 0.0))
        for _ in range(rng.poisson(styles[section.road].traffic_stops_per_km * section.length_m / 1000.0)):
            events.append((section.start_m + rng.uniform(0.0, section.length_m), 0.0, rng.uniform(2.0, 20.0)))
    events.append((route.length_m, 0.0, 0.0))              # arrive and stop
    return sorted((e for e in events if e[1] is not None), key=lambda e: e[0])


def driven_speed_profile(route, rng, departure='free', styles=None):
    """One driver on the route at 10 Hz: (time s, speed m/s, position m, the driver's speed factor)."""
    styles = styles or DRIVING_STYLES
    mean, std, low, high = DRIVER_FACTOR
    driver = float(np.clip(rng.normal(mean, std), low, high))
    traffic = {'free': 1.0, 'dense': 0.9, 'queue': 1.0}[departure]
    queue = None
    motorway = [s for s in route.sections if s.road == 'motorway']
    if departure == 'queue' and motorway:
        section = motorway[int(rng.integers(len(motorway)))]
        length = rng.uniform(1500.0, 3500.0)
        start = section.start_m + rng.uniform(0.0, max(section.length_m - length, 1.0))
        queue = (start, start + length, rng.uniform(15.0, 35.0) / 3.6)
    events = _events(route, rng, styles)
    t, v, z = 0.0, 0.0, 0.0
    noise = 0.0                                         # in units of the road's noise std
    times, speeds, positions = [0.0], [0.0], [0.0]
    event_index, waiting = 0, 0.0
    while z < route.length_m - 0.05:
        if waiting > 0.0:
            waiting -= STEP_S
            t += STEP_S
            times.append(t), speeds.append(0.0), positions.append(z)
            continue
        section = route.section_at(z)
        style = styles[section.road]
        alpha = math.exp(-STEP_S / style.noise_tau_s)
        noise = alpha * noise + math.sqrt(1 - alpha * alpha) * rng.normal(0.0, 1.0)
        noise = min(max(noise, -NOISE_CLIP), NOISE_CLIP)
        desired = section.limit_mps * driver * traffic + style.noise_std_mps * noise
        if queue and queue[0] <= z <= queue[1]:
            desired = queue[2] + 0.3 * style.noise_std_mps * noise
        desired = max(desired, 1.0)
        # brake in time for the next event and the next lower limit ahead
        decel_max = style.decel_max_mps2 * (1.0 - v / DECELERATION_SPEED_MPS)
        comfort = 0.7 * decel_max
        while event_index < len(events) and events[event_index][0] < z - 0.01:
            event_index += 1
        ahead = []
        if event_index < len(events):
            position, target, _ = events[event_index]
            ahead.append((position - z, target))
        for later in route.sections:
            if later.start_m > z and later.limit_mps * driver < v:
                ahead.append((later.start_m - z, later.limit_mps * driver * traffic))
                break
        if queue and z < queue[0]:
            ahead.append((queue[0] - z, queue[2]))
        for distance, target in ahead:
            if v * v - target * target >= 2.0 * comfort * max(distance - 2.0, 0.0):
                desired = min(desired, target)
                desired = min(desired, math.sqrt(max(target * target + 2.0 * comfort * max(distance - 2.0, 0.0), 0.0)))
        accel_max = style.accel_max_mps2 * (1.0 - v / ACCELERATION_SPEED_MPS)
        acceleration = (desired - v) / style.gap_s
        acceleration = min(max(acceleration, -decel_max), accel_max)
        v_new = max(v + acceleration * STEP_S, 0.0)
        z += 0.5 * (v + v_new) * STEP_S
        v = v_new
        t += STEP_S
        if event_index < len(events) and events[event_index][1] == 0.0 and v < 0.3 and (
                z >= events[event_index][0] - 1.0
                # the braking target reaches 0 at 2 m before the stop: a car at rest 1-2.5 m short
                # of it would creep towards it for ever (seen on fleet routes), so it has arrived
                or (v < 0.01 and z >= events[event_index][0] - 2.5)):
            v = 0.0
            waiting = events[event_index][2]
            event_index += 1
        if t > MAX_TRIP_S:
            raise ValueError(f"{route.name}: not at the end of the route after {MAX_TRIP_S / 3600:.0f} h of driving "
                             f"(at {z:.0f} of {route.length_m:.0f} m, speed {v:.2f} m/s)")
        times.append(t), speeds.append(v), positions.append(min(z, route.length_m))
    return np.array(times), np.array(speeds), np.array(positions), driver


def synthetic_trip(route, seed, index, departure, styles=None):
    """One synthetic trip, logged at 1 Hz like the real loggers."""
    rng = np.random.default_rng([seed, index])
    time, speed, position, driver = driven_speed_profile(route, rng, departure, styles)
    second = np.floor(time + 1e-9).astype(int)                      # mean over each second, as the real logs
    counts = np.bincount(second)
    keep = counts > 0
    speed_1hz = (np.bincount(second, weights=speed) / np.maximum(counts, 1))[keep]
    logged = np.arange(len(counts), dtype=float)[keep]
    position_1hz = np.interp(logged, time, position)
    lat, lon = route.lat_lon_at(position_1hz)
    offset = rng.uniform(-3.0, 3.0)                 # GPS altitude shifts 2-5 m between trips
    gps_noise = np.cumsum(rng.normal(0.0, 0.3, len(logged)))
    # a few metres, wandering: the walk less its 31 s moving average (edge-padded: zero padding
    # made the first and last 15 samples drift by tens of metres, generator version 1)
    gps_noise = gps_noise - np.convolve(np.pad(gps_noise, 15, mode='edge'), np.ones(31) / 31, mode='valid')
    altitude = np.round(route.altitude_at(position_1hz) + offset + 1.5 * gps_noise / max(gps_noise.std(), 1e-9))
    trip = Trip(f'synthetic_{index:02d}', logged, speed_1hz, lat, lon, altitude, start_time_ns=None,
                source=f'synthetic:{route.name}:seed={seed}:trip={index}')
    return trip, {'driver_factor': driver, 'departure': departure}


# Road classes by instantaneous speed, as the EU's real-driving-emissions test partitions a trip
# (Commission Regulation (EU) 2017/1151, Annex IIIA: urban up to 60 km/h, rural 60-90, motorway
# above 90): the real logs carry no road labels, so real and synthetic trips are split alike.
ROAD_CLASSES_KMH = {'urban': (0.0, 60.0), 'rural': (60.0, 90.0), 'motorway': (90.0, math.inf)}
STATISTICS = (('trips', 'trips', '{:.0f}'), ('km', 'km', '{:.0f}'), ('speed_mean_kmh', 'mean km/h', '{:.1f}'),
              ('speed_p95_kmh', 'p95 km/h', '{:.1f}'), ('accel_std_mps2', 'accel std m/s2', '{:.3f}'),
              ('accel_p95_mps2', 'accel p95', '{:.3f}'), ('decel_p05_mps2', 'decel p5', '{:.3f}'),
              ('stops_per_km', 'stops/km', '{:.3f}'), ('rpa_mps2', 'RPA m/s2', '{:.3f}'),
              ('idle_share', 'idle', '{:.3f}'))


def driving_statistics(trips, road=None):
    """Speed and acceleration distributions, stops per km, RPA and idle share over trips.

    ``road`` (a key of ROAD_CLASSES_KMH) restricts every figure to the 1 s intervals whose mean
    speed falls in that class; a stop and the standstill after it count as urban, where they are.
    """
    low, high = ROAD_CLASSES_KMH[road] if road else (0.0, math.inf)
    speeds, accelerations, stops, distance, rpa_numerator, idle, duration = [], [], 0, 0.0, 0.0, 0.0, 0.0
    for trip in trips:
        v, dt = trip.speed_mps, np.diff(trip.time_s)
        a = np.diff(v) / dt
        mid = 0.5 * (v[1:] + v[:-1])
        inside = (mid * 3.6 > low) & (mid * 3.6 <= high) if low > 0.0 else mid * 3.6 <= high
        moving = v > 0.5
        speeds.append(mid[inside])
        accelerations.append(a[inside])
        stops += int(np.sum((moving[:-1] & ~moving[1:])[inside]))
        distance += float(np.sum((mid * dt)[inside]))
        rpa_numerator += float(np.sum((mid * np.maximum(a, 0.0) * dt)[inside]))
        idle += float(np.sum((~moving[:-1] * dt)[inside]))
        duration += float(np.sum(dt[inside]))
    v = np.concatenate(speeds) * 3.6
    a = np.concatenate(accelerations)
    if not len(v) or distance <= 0.0:
        return {'trips': len(trips), 'km': 0.0} | {key: math.nan for key, _, _ in STATISTICS[2:]}
    return {
        'trips': len(trips), 'km': distance / 1000.0,
        'speed_mean_kmh': float(v.mean()), 'speed_p50_kmh': float(np.percentile(v, 50)),
        'speed_p95_kmh': float(np.percentile(v, 95)),
        'accel_std_mps2': float(a.std()), 'accel_p95_mps2': float(np.percentile(a, 95)),
        'decel_p05_mps2': float(np.percentile(a, 5)),
        'stops_per_km': stops / (distance / 1000.0), 'rpa_mps2': rpa_numerator / distance,
        'idle_share': idle / duration,
    }


def real_trips(folder):
    """Every trip of the real (not synthetic) scenarios under ``folder`` (a bags/ folder)."""
    from phev_core.scenario import load_scenario
    from phev_core.trip_bag import read_trip_bag

    trips = []
    for path in sorted(Path(folder).glob('*/scenario.yaml')):
        scenario = load_scenario(path)
        if not scenario.synthetic:
            trips += [read_trip_bag(bag) for bag in scenario.training + scenario.validation]
    return trips


def comparison_table(groups):
    """A text table of driving statistics: one row per (label, trips) group, all road classes and each."""
    lines = ['  '.join(f'{label:>14}' for label in ['data', 'road'] + [label for _, label, _ in STATISTICS])]
    for road in (None, *ROAD_CLASSES_KMH):
        for name, trips in groups:
            stats = driving_statistics(trips, road)
            lines.append('  '.join([f'{name:>14}', f'{road or "all":>14}']
                                   + [f'{fmt.format(stats[key]):>14}' for key, _, fmt in STATISTICS]))
    return '\n'.join(lines)
