"""The merge road: lane table and analytic lane geometry.

One description of the road (``LANES``) feeds both backends: the highway backend builds highway-env
``StraightLane`` / ``SineLane`` objects from it, the fast backend reads the flat arrays below inside
numba kernels.  The geometry functions reproduce highway-env's formulas operation for operation
(``local_coordinates``, ``heading_at``, ``on_lane``, ``is_reachable_from``, ``after_end``,
``distance_with_heading``) so that both backends compute the same floats.

Coordinates are world metres, y points "down" on screen: the ramp has larger y
(reference-code.md §1.1).  Lane codes are positions in ``LANES``; their order is also the order in
which the highway backend inserts lanes into its road network, which fixes the tie order of
``closest_lane`` in both backends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

LANE_WIDTH = 4.0
VEHICLE_LENGTH = 5.0  # AbstractLane.VEHICLE_LENGTH, used by the lane tests
ENDS = (220.0, 100.0, 100.0, 100.0)  # before, converging, merge, after
MERGE_START = ENDS[0] + ENDS[1]  # 320: entrance of the merge section
MERGE_END = MERGE_START + ENDS[2]  # 420: end of the merge section, where the obstacle stands
ROAD_END = MERGE_END + ENDS[3]  # 520
RAMP_Y = 6.5 + 4.0  # 10.5
OBSTACLE_X, OBSTACLE_Y = MERGE_END, 4.0
OBSTACLE_LENGTH = OBSTACLE_WIDTH = 2.0

STRAIGHT, SINE = 0, 1


@dataclass(frozen=True)
class LaneSpec:
    """One lane of the network: an edge (from, to, id) with its centre line."""

    index: tuple[str, str, int]
    kind: int
    start: tuple[float, float]
    end: tuple[float, float]
    forbidden: bool
    line_types: tuple[str, str]
    amplitude: float = 0.0
    pulsation: float = 0.0
    phase: float = 0.0


_SINE_AMPLITUDE = 3.25
_SINE_PULSATION = 2 * np.pi / (2 * ENDS[1])

# Insertion order = graph iteration order of highway-env's RoadNetwork (a, b, c, j, k nodes).
LANES: tuple[LaneSpec, ...] = (
    LaneSpec(("a", "b", 0), STRAIGHT, (0.0, 0.0), (MERGE_START, 0.0), False, ("continuous", "continuous")),
    LaneSpec(("b", "c", 0), STRAIGHT, (MERGE_START, 0.0), (MERGE_END, 0.0), False, ("continuous", "striped")),
    LaneSpec(("b", "c", 1), STRAIGHT, (MERGE_START, 4.0), (MERGE_END, 4.0), True, ("none", "continuous")),
    LaneSpec(("c", "d", 0), STRAIGHT, (MERGE_END, 0.0), (ROAD_END, 0.0), False, ("continuous", "continuous")),
    LaneSpec(("j", "k", 0), STRAIGHT, (0.0, RAMP_Y), (ENDS[0], RAMP_Y), True, ("continuous", "continuous")),
    LaneSpec(
        ("k", "b", 0),
        SINE,
        (ENDS[0], RAMP_Y - _SINE_AMPLITUDE),
        (MERGE_START, RAMP_Y - _SINE_AMPLITUDE),
        True,
        ("continuous", "continuous"),
        _SINE_AMPLITUDE,
        _SINE_PULSATION,
        np.pi / 2,
    ),
)
LANE_CODE: dict[tuple[str, str, int], int] = {lane.index: code for code, lane in enumerate(LANES)}
AB0, BC0, BC1, CD0, JK0, KB0 = (LANE_CODE[k] for k in [("a", "b", 0), ("b", "c", 0), ("b", "c", 1),
                                                        ("c", "d", 0), ("j", "k", 0), ("k", "b", 0)])
MERGE_LANE = BC1  # the 100 m merge section, ends at the obstacle
MAIN_LANES = (AB0, BC0, CD0)
RAMP_LANES = (JK0, KB0, BC1)
N_LANES = len(LANES)


def _lane_arrays():
    n = len(LANES)
    kind = np.zeros(n, np.int64)
    start = np.zeros((n, 2))
    direction = np.zeros((n, 2))
    length = np.zeros(n)
    heading = np.zeros(n)
    sine = np.zeros((n, 3))
    forbidden = np.zeros(n, np.bool_)
    for c, lane in enumerate(LANES):
        s, e = np.array(lane.start), np.array(lane.end)
        kind[c] = lane.kind
        start[c] = s
        length[c] = np.linalg.norm(e - s)
        direction[c] = (e - s) / length[c]
        heading[c] = np.arctan2(e[1] - s[1], e[0] - s[0])
        sine[c] = (lane.amplitude, lane.pulsation, lane.phase)
        forbidden[c] = lane.forbidden
    # Side lanes (same road, id -+ 1) and successors (the next road's lanes).
    side = -np.ones((n, 2), np.int64)  # [:, 0] = id - 1 ("left"), [:, 1] = id + 1 ("right")
    for c, lane in enumerate(LANES):
        f, t, i = lane.index
        side[c, 0] = LANE_CODE.get((f, t, i - 1), -1)
        side[c, 1] = LANE_CODE.get((f, t, i + 1), -1)
    succ = -np.ones((n, 4), np.int64)
    same_count = np.zeros(n, np.bool_)
    for c, lane in enumerate(LANES):
        f, t, i = lane.index
        here = [x for x in LANES if x.index[:2] == (f, t)]
        nexts = [x for x in LANES if x.index[0] == t]
        for k, x in enumerate(nexts):
            succ[c, k] = LANE_CODE[x.index]
        same_count[c] = len(nexts) > 0 and len(nexts) == len(here)
        if same_count[c]:
            succ[c, :] = -1
            succ[c, 0] = LANE_CODE.get((t, nexts[0].index[1], i), -1)
    return kind, start, direction, length, heading, sine, forbidden, side, succ


(LANE_KIND, LANE_START, LANE_DIR, LANE_LENGTH, LANE_HEADING, LANE_SINE, LANE_FORBIDDEN, LANE_SIDE,
 LANE_SUCC) = _lane_arrays()
# Lane groups of the fork's `surrounding_vehicles` (reference-code.md §6.3): a query on lane q accepts
# vehicles whose current lane is in LANE_GROUP[q].
LANE_GROUP = np.zeros((N_LANES, N_LANES), np.bool_)
for _q, _members in {
    AB0: (AB0, BC0), BC0: (AB0, BC0, CD0), CD0: (BC0, CD0),
    JK0: (JK0, KB0), KB0: (JK0, KB0, BC1), BC1: (KB0, BC1),
}.items():
    LANE_GROUP[_q, list(_members)] = True
# Road (from, to) of each lane as a small integer, for "same road, other lane" tests.
_ROADS = list(dict.fromkeys(lane.index[:2] for lane in LANES))
LANE_ROAD = np.array([_ROADS.index(lane.index[:2]) for lane in LANES], np.int64)
IS_MAIN = np.zeros(N_LANES, np.bool_)
IS_MAIN[list(MAIN_LANES)] = True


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


@njit(cache=True)
def closest_lane(x, y, heading):
    """Lane minimising |lateral| + out-of-range distance + |heading error| (first one on ties).

    Computes exactly highway-env's ``distance_with_heading`` for every lane that can still win, faster:
    the heading error of a straight lane is reused for the next straight lanes of the same heading (here
    all of them), and a sine lane whose trigonometry-free lower bound (``lateral_lower_bound``, heading
    error >= 0) already reaches the best distance so far is skipped -- it could not pass ``d < best_d``.
    """
    best, best_d = 0, np.inf
    memo_heading, memo_err = np.nan, 0.0  # NaN: nothing memoised yet (NaN != h always holds)
    for lane in range(LANE_KIND.shape[0]):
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
