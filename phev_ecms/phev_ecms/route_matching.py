"""Where on the plan's route the car is, from its GPS fix (compiled, numba): the map
matching that lets the laws of Sec. 5.1 read a plan in route distance (Sec. 4's route
model) when the car's odometer and the route's distance disagree (a trip that starts away
from the route, a detour, a loop left out).

``pack_geometry`` flattens a route's polyline into the block a law's data holds;
``matched_position`` projects a fix on it, searching from the last match on. Its state is
three slots of the caller's array from ``first`` on (M_* offsets).
"""

import math

import numpy as np

from phev_core.compiled import bisect_right, compiled

# a fix farther than OFF_ROUTE_M from the route's polyline is off the route (a consumer GPS
# is within ~10 m; the polyline's chords over 100 m segments cut curves of 200 m radius by
# 6 m); the match never steps back (at 100 Hz, a few metres back per step would let it walk
# back along a road the route drives both ways, as hilly_dc's does near its start) and
# steps ahead by at most what the odometer ran since the last match plus MATCH_AHEAD_M, or,
# after SKIP_SEARCH_M of odometer off the route, to the route's end (a trip that leaves out
# a loop the route drives). Off the route for more than OFF_ROUTE_GIVE_UP x the route's
# length (the GPS track and the route disagree), the position is dead-reckoned from the
# last match.
OFF_ROUTE_M = 100.0
MATCH_AHEAD_M = 50.0
OFF_ROUTE_GIVE_UP = 0.5
SKIP_SEARCH_M = 500.0
# between two points of the search window about as near (a road driven both ways, a loop),
# the one nearer where the odometer puts the car: 10 m along the route weigh as 1 m across
ALONG_WEIGHT = 0.01
METRES_PER_DEGREE = 6371000.0 * math.pi / 180.0

# the match's state: the last matched position, the odometer then, whether there was one
M_POSITION, M_ODOMETER, M_HAS_MATCH = range(3)
MATCH_SLOTS = 3


def pack_geometry(positions, latitudes, longitudes):
    """The route's polyline (positions m, latitudes and longitudes in degrees) as one flat
    block: [n, lat0, lon0, kx, positions, east m, north m] in a local frame about the route's
    start (routes are tens of km: the equirectangular projection's error is far below the
    GPS's)."""
    positions, latitudes, longitudes = (np.asarray(values, float) for values in (positions, latitudes, longitudes))
    lat0, lon0 = float(latitudes[0]), float(longitudes[0])
    kx = METRES_PER_DEGREE * math.cos(math.radians(lat0))
    return np.concatenate(([positions.size, lat0, lon0, kx], positions, (longitudes - lon0) * kx,
                           (latitudes - lat0) * METRES_PER_DEGREE))


@compiled
def matched_position(state, first, data, base, odometer, latitude, longitude):
    """The route position [m] of the fix (latitude, longitude) on the polyline packed at
    data[base] (``pack_geometry``), the match's state in state[first:first + MATCH_SLOTS].
    Off the route (a trip that starts before the route does, or a detour) the position
    holds where the car left it (0 before it first joins); without a fix (a NaN or
    impossible one) it is dead-reckoned from the last match by the odometer."""
    n = int(data[base])
    lat0, lon0, kx = data[base + 1], data[base + 2], data[base + 3]
    positions, xs, ys = base + 4, base + 4 + n, base + 4 + 2 * n
    length = data[positions + n - 1]
    matched = state[first + M_HAS_MATCH] != 0.0
    last = state[first + M_POSITION]
    advance = max(odometer - state[first + M_ODOMETER], 0.0)
    if not (abs(latitude) <= 90.0 and abs(longitude) <= 180.0) or advance > OFF_ROUTE_GIVE_UP * length:
        return min(last + advance, length)
    x, y = (longitude - lon0) * kx, (latitude - lat0) * METRES_PER_DEGREE
    low, high = last, last + advance + MATCH_AHEAD_M
    if matched and advance > SKIP_SEARCH_M:
        high = length                # off the route for a while: it may have skipped a loop of it
    predicted, along_weight = last + advance, ALONG_WEIGHT
    if not matched:
        low, along_weight = -1.0, 0.0
    best, best_position = math.inf, -1.0
    start = max(bisect_right(data, positions, n, low) - 1, 0)     # the segment holding ``low``
    for i in range(start, n - 1):
        s0, s1 = data[positions + i], data[positions + i + 1]
        if s0 > high:
            break
        x0, y0 = data[xs + i], data[ys + i]
        dx, dy = data[xs + i + 1] - x0, data[ys + i + 1] - y0
        span = dx * dx + dy * dy
        t = 0.0 if span <= 0.0 else ((x - x0) * dx + (y - y0) * dy) / span
        # the part of the segment inside the window only (a road driven both ways)
        t = min(max(t, max((low - s0) / (s1 - s0), 0.0)), min((high - s0) / (s1 - s0), 1.0))
        ex, ey = x - x0 - t * dx, y - y0 - t * dy
        distance2 = ex * ex + ey * ey
        along = s0 + t * (s1 - s0)
        score = distance2 + along_weight * (along - predicted) * (along - predicted)
        if distance2 <= OFF_ROUTE_M * OFF_ROUTE_M and score < best:
            best, best_position = score, along
    if best_position < 0.0:
        return last                              # off the route: hold
    state[first + M_POSITION] = best_position
    state[first + M_ODOMETER] = odometer
    state[first + M_HAS_MATCH] = 1.0
    return best_position
