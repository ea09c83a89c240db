"""The lane geometry as numba kernels on :mod:`repro.sim.road`'s lane table: highway-env's formulas operation for
operation (``local_coordinates``, ``heading_at``, ``on_lane``, ``is_reachable_from``, ``after_end``,
``distance_with_heading``, ``next_lane``) so that both backends compute the same floats, and ``closest_lane``.
The table's arrays are module-level constants here too, which numba compiles in.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from repro.sim.road import (
    LANE_DIR,
    LANE_FORBIDDEN,
    LANE_HEADING,
    LANE_KIND,
    LANE_LENGTH,
    LANE_SINE,
    LANE_START,
    LANE_SUCC,
    LANE_WIDTH,
    NET_END,
    NET_FIRST,
    NET_OBSTACLE,
    SINE,
    VEHICLE_LENGTH,
)

_OBSTACLE0 = (float(NET_OBSTACLE[0, 0]), float(NET_OBSTACLE[0, 1]))
_OBSTACLE1 = (float(NET_OBSTACLE[1, 0]), float(NET_OBSTACLE[1, 1]))


@njit(cache=True, inline="always")
def obstacle_of(net):
    """(x, y) of the obstacle closing road ``net``'s merge section (``NET_OBSTACLE``, as compile-time
    constants)."""
    if net == 0:
        return _OBSTACLE0
    return _OBSTACLE1


@njit(cache=True)
def local_coordinates(lane, x, y):
    """(longitudinal, lateral) of a world point in the lane frame (highway-env formulas)."""
    dx = x - LANE_START[lane, 0]
    dy = y - LANE_START[lane, 1]
    s = dx * LANE_DIR[lane, 0] + dy * LANE_DIR[lane, 1]
    r = dx * -LANE_DIR[lane, 1] + dy * LANE_DIR[lane, 0]
    if LANE_KIND[lane] == SINE:
        r = r - LANE_SINE[lane, 0] * math.sin(LANE_SINE[lane, 1] * s + LANE_SINE[lane, 2])
    return s, r


@njit(cache=True)
def longitudinal(lane, x, y):
    """The longitudinal coordinate of ``local_coordinates`` alone (same floats, no trigonometry)."""
    return (x - LANE_START[lane, 0]) * LANE_DIR[lane, 0] + (y - LANE_START[lane, 1]) * LANE_DIR[lane, 1]


@njit(cache=True)
def lateral_lower_bound(lane, x, y):
    """A lower bound of ``abs(local_coordinates(lane, x, y)[1])`` without trigonometry: |straight
    lateral| - |amplitude| for a sine lane (rounded, it stays a bound: |amplitude * sin| <= |amplitude|
    and rounding is monotone).  Exact for a straight lane."""
    r = (x - LANE_START[lane, 0]) * -LANE_DIR[lane, 1] + (y - LANE_START[lane, 1]) * LANE_DIR[lane, 0]
    if LANE_KIND[lane] == SINE:
        return abs(r) - abs(LANE_SINE[lane, 0])
    return abs(r)


@njit(cache=True)
def heading_at(lane, s):
    h = LANE_HEADING[lane]
    if LANE_KIND[lane] == SINE:
        a, w, p = LANE_SINE[lane, 0], LANE_SINE[lane, 1], LANE_SINE[lane, 2]
        h = h + math.atan(a * w * math.cos(w * s + p))
    return h


@njit(cache=True)
def lane_position(lane, s, r):
    if LANE_KIND[lane] == SINE:
        r = r + LANE_SINE[lane, 0] * math.sin(LANE_SINE[lane, 1] * s + LANE_SINE[lane, 2])
    x = LANE_START[lane, 0] + s * LANE_DIR[lane, 0] + r * -LANE_DIR[lane, 1]
    y = LANE_START[lane, 1] + s * LANE_DIR[lane, 1] + r * LANE_DIR[lane, 0]
    return x, y


@njit(cache=True)
def wrap_to_pi(a):
    """highway-env's ``((a + pi) % (2 pi)) - pi``.  On (0, 2 pi) the float modulo is the identity (fmod
    is exact), so the common case skips the library call; the result is the same float."""
    t = a + math.pi
    if 0.0 < t < 2 * math.pi:
        return t - math.pi
    return (t % (2 * math.pi)) - math.pi


@njit(cache=True)
def on_lane(lane, s, r, margin):
    return abs(r) <= LANE_WIDTH / 2 + margin and -VEHICLE_LENGTH <= s < LANE_LENGTH[lane] + VEHICLE_LENGTH


@njit(cache=True)
def is_reachable_from(lane, x, y):
    if LANE_FORBIDDEN[lane]:
        return False
    s, r = local_coordinates(lane, x, y)
    return abs(r) <= 2 * LANE_WIDTH and 0 <= s < LANE_LENGTH[lane] + VEHICLE_LENGTH


@njit(cache=True)
def after_end(lane, x, y):
    return longitudinal(lane, x, y) > LANE_LENGTH[lane] - VEHICLE_LENGTH / 2


@njit(cache=True)
def lane_distance(lane, x, y):
    """L1 distance of a point to a lane (highway-env ``AbstractLane.distance``)."""
    s, r = local_coordinates(lane, x, y)
    return abs(r) + max(s - LANE_LENGTH[lane], 0.0) + max(0.0 - s, 0.0)


@njit(cache=True, inline="always")
def _closest_in(x, y, heading, first, end):
    """``closest_lane`` over the lane codes first..end - 1 (one road's block)."""
    best, best_d = first, np.inf
    memo_heading, memo_err = np.nan, 0.0  # NaN: nothing memoised yet (NaN != h always holds)
    for lane in range(first, end):
        s = longitudinal(lane, x, y)
        if LANE_KIND[lane] == SINE:
            bound = lateral_lower_bound(lane, x, y) + max(s - LANE_LENGTH[lane], 0.0) + max(0.0 - s, 0.0)
            if bound >= best_d:
                continue
            _, r = local_coordinates(lane, x, y)
            d = abs(r) + max(s - LANE_LENGTH[lane], 0.0) + max(0.0 - s, 0.0)
            d += abs(wrap_to_pi(heading - heading_at(lane, s)))
        else:
            _, r = local_coordinates(lane, x, y)
            d = abs(r) + max(s - LANE_LENGTH[lane], 0.0) + max(0.0 - s, 0.0)
            if LANE_HEADING[lane] != memo_heading:
                memo_heading = LANE_HEADING[lane]
                memo_err = abs(wrap_to_pi(heading - memo_heading))
            d += memo_err
        if d < best_d:
            best, best_d = lane, d
    return best


# Each road's block as compile-time constants: with a literal trip count numba/LLVM unrolls the loop and
# folds every lane's constant kind and geometry (a run-time range costs ~10 % of a whole policy step).
_BLOCK0 = (int(NET_FIRST[0]), int(NET_END[0]))
_BLOCK1 = (int(NET_FIRST[1]), int(NET_END[1]))
assert len(NET_FIRST) == 2, "closest_lane dispatches on the two roads built"


@njit(cache=True)
def closest_lane(x, y, heading, net=0):
    """Lane of road ``net`` minimising |lateral| + out-of-range distance + |heading error| (first one on
    ties).

    Computes exactly highway-env's ``distance_with_heading`` for every lane that can still win, faster:
    the heading error of a straight lane is reused for the next straight lanes of the same heading (here
    all of them), and a sine lane whose trigonometry-free lower bound (``lateral_lower_bound``, heading
    error >= 0) already reaches the best distance so far is skipped -- it could not pass ``d < best_d``.
    """
    if net == 0:
        return _closest_in(x, y, heading, _BLOCK0[0], _BLOCK0[1])
    return _closest_in(x, y, heading, _BLOCK1[0], _BLOCK1[1])


@njit(cache=True)
def next_lane(lane, x, y):
    """Lane to follow after ``lane`` ends, as highway-env's ``next_lane`` without a route.

    Same lane count on the next road: keep the lane id; otherwise the next road's lane closest to the
    point projected on the current lane's centre line.  At the road end the lane itself.
    """
    if LANE_SUCC[lane, 0] < 0:
        return lane
    if LANE_SUCC[lane, 1] < 0:
        return LANE_SUCC[lane, 0]
    s = longitudinal(lane, x, y)
    px, py = lane_position(lane, s, 0.0)
    best, best_d = LANE_SUCC[lane, 0], np.inf
    for k in range(LANE_SUCC.shape[1]):
        c = LANE_SUCC[lane, k]
        if c < 0:
            break
        d = lane_distance(c, px, py)
        if d < best_d:
            best, best_d = c, d
    return best
