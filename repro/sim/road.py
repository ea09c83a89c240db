"""The merge roads: lane tables and analytic lane geometry.

One description per road (``RoadSpec``: the single through-lane road of the paper's main scenario and
the two through-lane road of §V-G) feeds both backends: the highway backend builds highway-env
``StraightLane`` / ``SineLane`` objects from it, the fast backend reads the flat arrays below inside
numba kernels (:mod:`repro.sim.road_kernels`: the lane geometry functions, highway-env's formulas operation for
operation).  This module is data only (no numba, no torch): figures and light layers read the geometry here.

Every road's lanes live in ONE lane table (``LANE_TABLE``): a lane code is a position in it, each road
a contiguous block of codes (the single-lane road first, codes 0-5, so its codes are those of
``LANES``).  A lane code therefore also names its road (``LANE_NET``): every per-lane rule works on any
road unchanged, and what is per road (the lanes ``closest_lane`` compares, the obstacle) is looked up
from a lane code or a road id.  The scenario's special lanes and relations -- the merge section, the
main road, side lanes, successors, the lane groups of the neighbour slots and which lane a slot pair
looks at (own lane, side lane, "observe the ramp") -- are derived from the lane geometry of each road
(``_derive``), never listed per road.  The arrays are module-level constants, which numba compiles in.

Coordinates are world metres, y points "down" on screen: the ramp has larger y
(reference-code.md §1.1, §8).  A road's lane order is also the order in which the highway backend
inserts its lanes into its road network, which fixes the tie order of ``closest_lane`` in both backends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from repro.scenario import ENDS, LANE_COUNTS, LANE_WIDTH, MERGE_END, MERGE_START, RAMP_Y, ROAD_END  # noqa: F401

VEHICLE_LENGTH = 5.0  # AbstractLane.VEHICLE_LENGTH, used by the lane tests
OBSTACLE_X, OBSTACLE_Y = MERGE_END, 4.0  # the single-lane road's obstacle (RoadSpec.obstacle in general)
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


def merge_road_lanes(through: int) -> tuple[LaneSpec, ...]:
    """The lanes of the merge road with ``through`` through lanes (reference-code.md §1.1; §8 for 2):
    through lane i at y = 4 i on the edges a-b, b-c, c-d; the ramp (j-k, the sine lane k-b, the merge
    section (b, c, through) ending at the obstacle) shifted down 4 m per extra through lane.  Listed in
    the graph iteration order of highway-env's RoadNetwork (a, b, c, j, k nodes)."""
    shift = LANE_WIDTH * (through - 1)
    ramp_y = RAMP_Y + shift
    merge_y = LANE_WIDTH * through

    def lines(i: int, merge_side: bool) -> tuple[str, str]:
        right = "continuous" if i == through - 1 and not merge_side else "striped"
        return ("continuous" if i == 0 else "none", right)

    def through_lanes(f: str, t: str, x0: float, x1: float, merge_side: bool = False):
        return [LaneSpec((f, t, i), STRAIGHT, (x0, LANE_WIDTH * i), (x1, LANE_WIDTH * i), False,
                         lines(i, merge_side)) for i in range(through)]

    return tuple(
        through_lanes("a", "b", 0.0, MERGE_START)
        + through_lanes("b", "c", MERGE_START, MERGE_END, merge_side=True)
        + [LaneSpec(("b", "c", through), STRAIGHT, (MERGE_START, merge_y), (MERGE_END, merge_y), True,
                    ("none", "continuous"))]
        + through_lanes("c", "d", MERGE_END, ROAD_END)
        + [LaneSpec(("j", "k", 0), STRAIGHT, (0.0, ramp_y), (ENDS[0], ramp_y), True, ("continuous", "continuous")),
           LaneSpec(("k", "b", 0), SINE, (ENDS[0], ramp_y - _SINE_AMPLITUDE), (MERGE_START, ramp_y - _SINE_AMPLITUDE),
                    True, ("continuous", "continuous"), _SINE_AMPLITUDE, _SINE_PULSATION, np.pi / 2)])


@dataclass(frozen=True)
class RoadSpec:
    """One road of the lane table: its lanes (highway-env insertion order) and where they sit in it."""

    through: int  # number of through lanes
    lanes: tuple[LaneSpec, ...]
    net: int  # road id (``LANE_NET``)
    first: int  # lane code of lanes[0]
    code: dict = field(compare=False, hash=False, repr=False)  # (from, to, id) -> lane code

    def lane_code(self, index) -> int:
        try:
            return self.code[index]
        except (KeyError, TypeError):
            pass
        try:
            return self.code[tuple(index)]
        except (KeyError, TypeError):
            raise ValueError(f"lane {tuple(index)!r} is not on the {self.through}-through-lane road; its lanes "
                             f"are {sorted(self.code)}") from None

    @property
    def codes(self) -> range:
        return range(self.first, self.first + len(self.lanes))

    @property
    def merge_lane(self) -> int:
        return int(NET_MERGE[self.net])

    @property
    def obstacle(self) -> tuple[float, float]:
        return float(NET_OBSTACLE[self.net, 0]), float(NET_OBSTACLE[self.net, 1])

    @property
    def main_lanes(self) -> tuple[int, ...]:
        return tuple(c for c in self.codes if IS_MAIN[c])

    @property
    def ramp_lanes(self) -> tuple[int, ...]:
        return tuple(c for c in self.codes if not IS_MAIN[c])


def _roads(counts) -> tuple[RoadSpec, ...]:
    out, first = [], 0
    for net, through in enumerate(counts):
        lanes = merge_road_lanes(through)
        out.append(RoadSpec(through, lanes, net, first, {lane.index: first + k for k, lane in enumerate(lanes)}))
        first += len(lanes)
    return tuple(out)


THROUGH_LANES = LANE_COUNTS  # the roads built: the paper's main scenario and §V-G's multiple through lanes
ROADS: dict[int, RoadSpec] = {r.through: r for r in _roads(THROUGH_LANES)}
LANE_TABLE: tuple[LaneSpec, ...] = tuple(lane for r in ROADS.values() for lane in r.lanes)
N_ALL_LANES = len(LANE_TABLE)
SINGLE = ROADS[1]

# --- the single through-lane road by name (its codes are the first block of the table) -------------------
LANES: tuple[LaneSpec, ...] = SINGLE.lanes
LANE_CODE: dict[tuple[str, str, int], int] = dict(SINGLE.code)
AB0, BC0, BC1, CD0, JK0, KB0 = (LANE_CODE[k] for k in [("a", "b", 0), ("b", "c", 0), ("b", "c", 1),
                                                        ("c", "d", 0), ("j", "k", 0), ("k", "b", 0)])
N_LANES = len(LANES)


def road_spec(through: int) -> RoadSpec:
    """The road with ``through`` through lanes (ValueError naming the ones built)."""
    if isinstance(through, bool) or through not in ROADS:
        raise ValueError(f"lanes={through!r}: the scenario has {' or '.join(map(str, THROUGH_LANES))} through "
                         f"lane(s)")
    return ROADS[through]


def _centre_point(lane: LaneSpec, at_end: bool) -> np.ndarray:
    """The centre line's start or end point (a sine lane's is offset from its base line by its sine)."""
    p = np.array(lane.end if at_end else lane.start, float)
    if lane.kind == SINE:
        s = float(np.linalg.norm(np.array(lane.end) - np.array(lane.start))) if at_end else 0.0
        p[1] += lane.amplitude * math.sin(lane.pulsation * s + lane.phase)
    return p


def _derive():
    """Per-lane arrays of the whole table; every relation is computed per road from its lane geometry."""
    n = N_ALL_LANES
    kind = np.zeros(n, np.int64)
    start = np.zeros((n, 2))
    direction = np.zeros((n, 2))
    length = np.zeros(n)
    heading = np.zeros(n)
    sine = np.zeros((n, 3))
    forbidden = np.zeros(n, np.bool_)
    for c, lane in enumerate(LANE_TABLE):
        s, e = np.array(lane.start), np.array(lane.end)
        kind[c] = lane.kind
        start[c] = s
        length[c] = np.linalg.norm(e - s)
        direction[c] = (e - s) / length[c]
        heading[c] = np.arctan2(e[1] - s[1], e[0] - s[0])
        sine[c] = (lane.amplitude, lane.pulsation, lane.phase)
        forbidden[c] = lane.forbidden
    net_of = np.zeros(n, np.int64)
    side = -np.ones((n, 2), np.int64)  # [:, 0] = id - 1 ("left"), [:, 1] = id + 1 ("right")
    succ = -np.ones((n, 4), np.int64)  # next road's lanes (highway-env ``next_lane`` candidates)
    group = np.zeros((n, n), np.bool_)
    slot = -np.ones((n, 2), np.int64)  # query lanes of the (left, right) slot pairs
    slot_along = -np.ones((n, 2), np.int64)  # the same past ``along_x`` ("observe the ramp")
    along_x = np.full(n, np.inf)
    is_main = ~forbidden  # the main road = the lanes one may change into
    is_merge = np.zeros(n, np.bool_)
    nets = list(ROADS.values())
    net_first = np.array([r.first for r in nets], np.int64)
    net_end = np.array([r.first + len(r.lanes) for r in nets], np.int64)
    net_merge = np.zeros(len(nets), np.int64)
    net_obstacle = np.zeros((len(nets), 2))
    for r in nets:
        code = r.code
        ends = {c: _centre_point(LANE_TABLE[c], True) for c in r.codes}
        starts = {c: _centre_point(LANE_TABLE[c], False) for c in r.codes}
        for c in r.codes:
            f, t, i = LANE_TABLE[c].index
            net_of[c] = r.net
            side[c, 0] = code.get((f, t, i - 1), -1)
            side[c, 1] = code.get((f, t, i + 1), -1)
            here = [x for x in r.lanes if x.index[:2] == (f, t)]
            nexts = [x for x in r.lanes if x.index[0] == t]
            for k, x in enumerate(nexts):
                succ[c, k] = code[x.index]
            if nexts and len(nexts) == len(here):  # same lane count: keep the lane id
                succ[c, :] = -1
                succ[c, 0] = code.get((t, nexts[0].index[1], i), -1)
        # The merge section: a forbidden lane beside a lane one may drive (the ramp's last segment); the
        # obstacle stands at its end.
        merge = [c for c in r.codes if forbidden[c] and any(s >= 0 and not forbidden[s] for s in side[c])]
        assert len(merge) == 1, "a merge road has one merge section"
        net_merge[r.net] = merge[0]
        is_merge[merge[0]] = True
        net_obstacle[r.net] = ends[merge[0]]

        # Lane groups (reference-code.md §6.3): a query on q accepts vehicles on q and on the lanes
        # continuing it, one segment back and one ahead (a centre line ending where the other starts).
        def continues(a, b, ends=ends, starts=starts):  # b starts where a ends
            return np.allclose(ends[a], starts[b], atol=1e-9)

        for q in r.codes:
            group[q, q] = True
            for c in r.codes:
                if continues(c, q) or continues(q, c):
                    group[q, c] = True

        # Slot pairs: own lane + a partner lane, the left pair the one with the smaller y.  The partner is
        # the side lane toward the ramp if there is one, else the other side lane; a lane ending at the
        # same node as a lane of another road, one lane width beside it there (a-b's ramp-side lane and
        # the sine ramp k-b), takes that lane as partner once the ego is past that lane's start x.
        def pair(c, partner, ends=ends):
            if partner < 0:  # own lane only: the main road's on the left, the ramp's on the right
                return (c, -1) if is_main[c] else (-1, c)
            return (c, partner) if ends[partner][1] > ends[c][1] else (partner, c)

        for c in r.codes:
            right, left = side[c, 1], side[c, 0]
            slot[c] = pair(c, right if right >= 0 else left)
            f, t, _ = LANE_TABLE[c].index
            beside = [o for o in r.codes if LANE_TABLE[o].index[1] == t and LANE_TABLE[o].index[:2] != (f, t)
                      and abs(np.linalg.norm(ends[o] - ends[c]) - LANE_WIDTH) < 1e-9]
            if beside:
                slot_along[c] = pair(c, beside[0])
                along_x[c] = start[beside[0], 0]
            else:
                slot_along[c] = slot[c]
    roads_of = {}
    lane_road = np.array([roads_of.setdefault((net_of[c],) + LANE_TABLE[c].index[:2], len(roads_of))
                          for c in range(n)], np.int64)
    return (kind, start, direction, length, heading, sine, forbidden, side, succ, net_of, net_first, net_end,
            net_merge, net_obstacle, is_main, is_merge, group, slot, slot_along, along_x, lane_road)


(LANE_KIND, LANE_START, LANE_DIR, LANE_LENGTH, LANE_HEADING, LANE_SINE, LANE_FORBIDDEN, LANE_SIDE, LANE_SUCC,
 LANE_NET, NET_FIRST, NET_END, NET_MERGE, NET_OBSTACLE, IS_MAIN, IS_MERGE, LANE_GROUP, SLOT_QUERY,
 SLOT_QUERY_ALONG, SLOT_ALONG_X, LANE_ROAD) = _derive()
# LANE_GROUP: the lane groups of the fork's `surrounding_vehicles` (reference-code.md §6.3): a query on lane q
# accepts vehicles whose current lane is in LANE_GROUP[q].  LANE_ROAD: road (from, to) of each lane as a
# small integer, for "same road, other lane" tests.
MERGE_LANE = BC1  # the single-lane road's 100 m merge section, ends at the obstacle
MAIN_LANES = SINGLE.main_lanes
RAMP_LANES = SINGLE.ramp_lanes
assert MAIN_LANES == (AB0, BC0, CD0) and set(RAMP_LANES) == {JK0, KB0, BC1}
assert SINGLE.obstacle == (OBSTACLE_X, OBSTACLE_Y)
