"""Route model from logged trips: the piecewise-linear (PWL) drive cycle of Sec. 4, Eq. 18.

Alignment: the trips of a route differ in length by tens of metres (odometer error, lane
and parking differences). Each trip's distance axis is stretched to the median length of
the training trips, so that all start and end together, and speed and altitude are
resampled on a common grid (default 10 m) over that distance.

Fit (Eq. 18): for speed and for altitude separately,

    minimise   sum_q || u_hat - u_q ||_2  +  eps * || alpha ||_1
    subject to u_hat_j = alpha_k (z_j - z_k) + beta_k   on segment k (p grid points)
               continuity at every breakpoint,

with beta_k the value at the segment's start (the paper writes alpha_k z_j + beta_k; the
shifted intercept is the same program, better scaled). Slopes are in units per km and
eps = 0.03 (in m/s or m): on the hilly route it keeps the speed fit within 3 % of the
unregularised RMS error (1.97 vs 1.91 m/s) with half as many slope changes (66 of 142),
while eps = 1 flattens the profile to one constant speed.

The fitted model is a phev_core.route_model.RouteModel (the contract a plan carries to
the car); its per-segment speed, acceleration, grade and travel time are defined there.
"""

import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from phev_core.errors import InputError
from phev_core.route_model import RouteModel
from phev_core.trip import haversine_m

@dataclass(frozen=True)
class RouteFit:
    model: RouteModel
    grid_m: np.ndarray
    speed_samples: np.ndarray     # Q x (D+1), aligned trips on the grid
    altitude_samples: np.ndarray
    speed_fit: np.ndarray         # D+1
    altitude_fit: np.ndarray
    speed_rms: float
    altitude_rms: float
    solve_time_s: float
    trip_names: tuple


# A training trip shorter than this drove no route (a parked car's log, a test of the logger).
MIN_TRIP_LENGTH_M = 100.0


def check_same_route(trips, tolerance_m=1000.0):
    """Trips of one route start and end at the same places (within ``tolerance_m``), and
    each drives at least MIN_TRIP_LENGTH_M."""
    if not trips:
        raise InputError('training trips', 'trips', 0, 'at least one usable trip is needed')
    for trip in trips:
        if not trip.length_m >= MIN_TRIP_LENGTH_M:
            raise InputError(trip.source or trip.name, 'length', f"{trip.length_m:.0f} m",
                             f"the trip drives less than {MIN_TRIP_LENGTH_M:.0f} m (a parked car's log?); a training "
                             "trip must drive the route")
    first = trips[0]
    for trip in trips[1:]:
        for label, i in (('start', 0), ('end', -1)):
            gap = haversine_m(first.latitude_deg[i], first.longitude_deg[i], trip.latitude_deg[i],
                              trip.longitude_deg[i])
            if gap > tolerance_m:
                raise InputError(trip.source or trip.name, f'{label} position', round(gap),
                                 f"m from the {label} of {first.name}: trips of different routes "
                                 f"(more than {tolerance_m:.0f} m apart)")


def align(trips, grid_step_m, segment_m):
    """Stretch every trip to the median length; sample speed and altitude on the grid."""
    length = float(np.median([trip.length_m for trip in trips]))
    points_per_segment = max(1, int(round(segment_m / grid_step_m)))
    segments = max(1, int(round(length / (points_per_segment * grid_step_m))))
    grid = np.linspace(0.0, length, segments * points_per_segment + 1)
    speeds, altitudes = [], []
    for trip in trips:
        distance = trip.distance_m * (length / trip.length_m)
        unique, first = np.unique(distance, return_index=True)
        speeds.append(np.interp(grid, unique, trip.speed_mps[first]))
        altitudes.append(np.interp(grid, unique, trip.altitude_m[first]))
    return grid, points_per_segment, segments, np.array(speeds), np.array(altitudes)


def route_geometry(trips, boundaries):
    """Latitude and longitude at each boundary, from the training trip whose length is
    nearest the median (its distance stretched as in ``align``): one path that was driven,
    never an average of two (two trips that part around an obstacle would average to a
    line through it)."""
    length = float(boundaries[-1])
    trip = min(trips, key=lambda t: abs(t.length_m - length))
    distance, first = np.unique(trip.distance_m * (length / trip.length_m), return_index=True)
    return (np.interp(boundaries, distance, trip.latitude_deg[first]),
            np.interp(boundaries, distance, trip.longitude_deg[first]))


def fit_pwl(grid, points_per_segment, segments, samples, eps):
    """Eq. 18 for one quantity; returns the breakpoint values (N+1) and u_hat on the grid."""
    d = len(grid)
    z_km = grid / 1000.0
    segment_of = np.minimum(np.arange(d) // points_per_segment, segments - 1)
    start_km = z_km[segment_of * points_per_segment]
    rows = np.arange(d)
    slope_map = sp.csr_matrix((z_km - start_km, (rows, segment_of)), shape=(d, segments))
    offset_map = sp.csr_matrix((np.ones(d), (rows, segment_of)), shape=(d, segments))
    breaks = np.arange(1, segments) * points_per_segment
    segment_km = z_km[breaks] - z_km[breaks - points_per_segment] if segments > 1 else np.zeros(0)

    alpha = cp.Variable(segments, name='slope_per_km')
    beta = cp.Variable(segments, name='value_at_segment_start')
    u_hat = slope_map @ alpha + offset_map @ beta
    objective = cp.Minimize(sum(cp.norm(u_hat - u_q, 2) for u_q in samples) + eps * cp.norm(alpha, 1))
    constraints = []
    if segments > 1:
        constraints.append(cp.multiply(alpha[:-1], segment_km) + beta[:-1] == beta[1:])   # continuity
    problem = cp.Problem(objective, constraints)
    problem.solve(solver=cp.CLARABEL)
    if problem.status not in (cp.OPTIMAL,):
        raise RuntimeError(f"route fit: solver status {problem.status}")
    values = np.concatenate((beta.value, [alpha.value[-1] * (z_km[-1] - z_km[-1 - points_per_segment])
                                          + beta.value[-1]]))
    return values, np.asarray(u_hat.value).ravel()


def fit_route(trips, route_id='route', grid_step_m=10.0, segment_m=100.0, eps_speed=0.03, eps_altitude=0.03,
              stop_speed=2.0, per_trip=True):
    """Fit the PWL route model of Eq. 18 to training trips (phev_core Trip objects).
    ``per_trip``: also fit each trip alone (RouteModel.trip_speeds, which only the DP over
    the trips' demands reads: one more convex program per trip); off, trip_speeds is None."""
    check_same_route(trips)
    start = time.perf_counter()
    grid, p, n, speeds, altitudes = align(trips, grid_step_m, segment_m)
    speed_values, speed_fit = fit_pwl(grid, p, n, speeds, eps_speed)
    altitude_values, altitude_fit = fit_pwl(grid, p, n, altitudes, eps_altitude)
    # each trip alone, for the DP over the trips' demands (one trip: the fit above)
    if not per_trip:
        trip_speeds = None
    elif len(trips) > 1:
        trip_speeds = np.maximum([fit_pwl(grid, p, n, speeds[q:q + 1], eps_speed)[0] for q in range(len(trips))], 0.0)
    else:
        trip_speeds = np.maximum(speed_values[None, :], 0.0)
    elapsed = time.perf_counter() - start
    boundaries = grid[::p]
    model = RouteModel(route_id, boundaries, np.maximum(speed_values, 0.0), altitude_values, stop_speed, trip_speeds,
                       *route_geometry(trips, boundaries))
    return RouteFit(
        model=model, grid_m=grid, speed_samples=speeds, altitude_samples=altitudes,
        speed_fit=speed_fit, altitude_fit=altitude_fit,
        speed_rms=float(np.sqrt(np.mean((speeds - speed_fit) ** 2))),
        altitude_rms=float(np.sqrt(np.mean((altitudes - altitude_fit) ** 2))),
        solve_time_s=elapsed, trip_names=tuple(trip.name for trip in trips))
