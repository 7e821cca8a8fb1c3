"""The route model: the piecewise-linear drive cycle of the paper's Sec. 4 (Eq. 18) as the
planner fits it and as a plan carries it to the car (segment boundaries, speed and
altitude at each boundary).

Per segment k (length dz): speed v_k = (v(z_k) + v(z_k+1)) / 2 (the paper's approximation
on accelerating segments, exact on constant ones), acceleration from the kinematics
(v_k+1^2 - v_k^2) / (2 dz), grade atan of the altitude slope, and travel time
t_k = dz / max(v_k, stop_speed): near a stop the average speed of the fitted profile tends
to zero and the time would blow up, so it is clamped at ``stop_speed`` (default 2 m/s,
i.e. at most 50 s per 100 m).

Geometry: the latitude and longitude of each boundary (from one training trip's GPS), so
that the car can find where on the route it is by its GPS fix (phev_ecms.ecms_core's
``route_position``) rather than by its odometer: a trip that starts away from the route,
or leaves it for a detour, has an odometer that runs ahead of the route. None for a model
without GPS (e.g. one built by hand); the ECMS then uses the odometer.

The fit itself (cvxpy) stays in phev_planner.route_fitting; this module is numpy only.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RouteModel:
    route_id: str
    boundaries_m: np.ndarray      # N+1
    boundary_speed: np.ndarray    # N+1, m/s
    boundary_altitude: np.ndarray  # N+1, m
    stop_speed: float = 2.0
    # Q x (N+1): each training trip's speed fitted alone (Eq. 18 on one trip), for the DP
    # over the trips' demands ('dp_expected'); None for a model not fitted from trips
    trip_speeds: np.ndarray = None
    boundary_latitude: np.ndarray = None   # N+1, degrees (None: no geometry)
    boundary_longitude: np.ndarray = None  # N+1, degrees

    @property
    def has_geometry(self):
        return self.boundary_latitude is not None and len(self.boundary_latitude) == len(self.boundaries_m)

    @property
    def segments(self):
        return len(self.boundaries_m) - 1

    @property
    def segment_length(self):
        return np.diff(self.boundaries_m)

    @property
    def speed(self):
        return 0.5 * (self.boundary_speed[1:] + self.boundary_speed[:-1])

    @property
    def acceleration(self):
        return (self.boundary_speed[1:] ** 2 - self.boundary_speed[:-1] ** 2) / (2.0 * self.segment_length)

    @property
    def grade(self):
        return np.arctan(np.diff(self.boundary_altitude) / self.segment_length)

    @property
    def travel_time(self):
        return self.segment_length / np.maximum(self.speed, self.stop_speed)

    def remaining(self, position_m):
        """The route from the boundary at or just before ``position_m`` to the end."""
        start = int(np.clip(np.searchsorted(self.boundaries_m, position_m, side='right') - 1, 0, self.segments - 1))
        return RouteModel(self.route_id, self.boundaries_m[start:], self.boundary_speed[start:],
                          self.boundary_altitude[start:], self.stop_speed,
                          None if self.trip_speeds is None else self.trip_speeds[:, start:],
                          *((self.boundary_latitude[start:], self.boundary_longitude[start:]) if self.has_geometry
                            else (None, None)))

    def trip_routes(self):
        """The route as each training trip drove it (its own speeds, the route's altitude)."""
        if self.trip_speeds is None:
            return []
        return [RouteModel(self.route_id, self.boundaries_m, speeds, self.boundary_altitude, self.stop_speed,
                           None, self.boundary_latitude, self.boundary_longitude)
                for speeds in self.trip_speeds]
