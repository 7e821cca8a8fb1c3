"""What the plant replays from a trip: the driver's speed reference over time and the
road's grade over distance.

The speed reference is the logged speed, linearly interpolated onto the 100 Hz steps;
its derivative (central differences of the interpolated trace) is the driver's
acceleration feed-forward. Grade comes from GPS altitude over distance: the altitude is
resampled on a 10 m distance grid, smoothed with a centred moving average (default
300 m: GPS altitude has whole-metre steps and a few metres of noise, which would
otherwise read as +-10 % grades), and differentiated.
"""

import math

import numpy as np


class SpeedReference:
    def __init__(self, trip, dt):
        self.dt = dt
        self.steps = int(math.floor(trip.duration_s / dt + 1e-9)) + 1
        times = np.arange(self.steps) * dt
        speed = np.interp(times, trip.time_s, trip.speed_mps)
        acceleration = np.gradient(speed, dt) if self.steps > 1 else np.zeros(1)
        self.speed = speed                  # arrays: the compiled plant reads them whole
        self.acceleration = acceleration
        self.time = times


class GradeProfile:
    def __init__(self, trip, grid_m=10.0, smoothing_m=300.0):
        distance, first = np.unique(trip.distance_m, return_index=True)
        altitude = trip.altitude_m[first]
        length = max(distance[-1], grid_m)
        grid = np.arange(0.0, length + grid_m, grid_m)
        resampled = np.interp(grid, distance, altitude)
        half = max(1, int(round(smoothing_m / grid_m / 2)))
        padded = np.concatenate((np.full(half, resampled[0]), resampled, np.full(half, resampled[-1])))
        kernel = np.ones(2 * half + 1) / (2 * half + 1)
        smooth = np.convolve(padded, kernel, mode='valid')
        self.grid_m = grid_m
        self.altitude = smooth.tolist()
        self.grade = np.arctan(np.gradient(smooth, grid_m)).tolist()
        # the GPS track on the same grid (unsmoothed): where the car is, for the ECMS's route position
        self.latitude = np.interp(grid, distance, trip.latitude_deg[first]).tolist()
        self.longitude = np.interp(grid, distance, trip.longitude_deg[first]).tolist()
        self.last = len(self.grade) - 1

    def at(self, position):
        """Road slope [rad] at a distance along the route (held beyond the ends)."""
        index = int(position / self.grid_m)
        if index < 0:
            return self.grade[0]
        if index >= self.last:
            return self.grade[self.last]
        w = position / self.grid_m - index
        return self.grade[index] + w * (self.grade[index + 1] - self.grade[index])

    def altitude_at(self, position):
        index = min(max(int(position / self.grid_m), 0), self.last - 1)
        w = min(max(position / self.grid_m - index, 0.0), 1.0)
        return self.altitude[index] + w * (self.altitude[index + 1] - self.altitude[index])
