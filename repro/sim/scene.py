"""Scenes: which vehicles start where.  Sampling them is shared by every backend.

``sample_scene`` draws a scene from the environment's own generator in a fixed, documented order, so
that every backend places the same vehicles for the same seed (reference-code.md §1.2; the draws are
numpy ``Generator`` draws in the fork's order):

1. number of CAVs (``choice`` of the density's range; skipped when ``n_cav`` is given),
2. number of HDVs,
3. CAV spawn points on the main road (``n // 2``, without replacement), 4. CAV points on the ramp
   (the rest), 5.-6. the same two draws for the HDVs from the points left,
7. initial speeds ``random(n + m) * 2 + 25``, 8. position noise ``random(n + m) * 3 - 1.5``,
both consumed in vehicle order: CAVs on main, CAVs on ramp, HDVs on main, HDVs on ramp.

With two through lanes (DECISIONS.md §6, reference-code.md §8) the same draws are made per spawn lane:
lane 0, lane 1, then the ramp, ``n // 3`` vehicles on each through lane and the rest (``n - 2 (n // 3)``,
not the authors' ``n - 2 n // 3``, which drops one when n = 2 mod 3) on the ramp.  Hard scenes can need
more ramp points than there are (up to 4 CAVs + 4 HDVs for 6): HDVs beyond the ramp's free points go to
the through lanes, lane 0 first (docs/deviations.md, "Multi-lane").  With one through lane that never
happens, and the draws are exactly those above.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from repro.scenario import (  # noqa: F401  (densities, re-exported: the scene's vocabulary)
    DENSITY,
    DENSITY_BY_LANES,
    DENSITY_MULTI,
    MAX_CAV_BY_LANES,
    MAX_VEHICLES_BY_LANES,
    MODES,
)
from repro.sim.road import ROADS, road_spec

MAX_CAV = MAX_CAV_BY_LANES[1]
MAX_VEHICLES = MAX_VEHICLES_BY_LANES[1]
MAIN_SPAWN = np.array([10.0, 50.0, 90.0, 130.0, 170.0, 210.0])
RAMP_SPAWN = np.array([5.0, 45.0, 85.0, 125.0, 165.0, 205.0])
MAIN_LANE = ("a", "b", 0)
RAMP_LANE = ("j", "k", 0)
# Spawn lanes and points in draw order: the through lanes (lane 0 first), then the ramp (reference-code.md
# §1.2; §8: lane 1 uses the ramp's points).
SPAWN_BY_LANES = {
    1: ((MAIN_LANE, MAIN_SPAWN), (RAMP_LANE, RAMP_SPAWN)),
    2: ((MAIN_LANE, MAIN_SPAWN), (("a", "b", 1), RAMP_SPAWN), (RAMP_LANE, RAMP_SPAWN)),
}
_ALL_LANES = frozenset(index for r in ROADS.values() for index in r.code)


def density(mode: str, lanes: int = 1):
    """((CAV lo, hi), (HDV lo, hi)) of a traffic density on the road with ``lanes`` through lanes."""
    road_spec(lanes)
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")
    return DENSITY_BY_LANES[lanes][mode]


def spawn_counts(count: int, free: list[int]) -> list[int]:
    """Vehicles per spawn lane (through lanes, then the ramp): ``count // k`` on each of the k - 1 through
    lanes, the rest on the ramp; what does not fit on the ramp's ``free[-1]`` points goes to the through
    lanes in turn, lane 0 first."""
    through = len(free) - 1
    share = count // (through + 1)
    counts = [share] * through + [count - through * share]
    if counts[-1] <= free[-1] and share <= min(free[:-1]):  # the common case: everything fits
        return counts
    over = max(0, counts[-1] - free[-1])
    counts[-1] -= over
    for k in range(over):
        counts[k % through] += 1
    if any(c > f for c, f in zip(counts, free, strict=True)):
        raise ValueError(f"{count} vehicles do not fit the free spawn points {free}")
    return counts


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle of a scene, placed on ``lane`` at longitudinal ``s`` with heading along the lane.

    ``target_speed``: HDVs' IDM desired speed (default: the initial speed); for CAVs the speed level
    they start tracking (default: the level nearest the initial speed).
    """

    kind: str
    lane: tuple
    s: float
    speed: float
    target_speed: float | None = None

    def __post_init__(self):
        if self.kind not in ("cav", "hdv"):
            raise ValueError(f"vehicle kind must be 'cav' or 'hdv', got {self.kind!r}")
        if tuple(self.lane) not in _ALL_LANES:
            raise ValueError(f"unknown lane {self.lane!r}; lanes are {sorted(_ALL_LANES)}")
        object.__setattr__(self, "lane", tuple(self.lane))


@dataclass(frozen=True)
class Scene:
    """The vehicles of an episode's start, CAVs first (in agent order), then HDVs."""

    vehicles: tuple[VehicleSpec, ...] = field(default_factory=tuple)

    def __post_init__(self):
        object.__setattr__(self, "vehicles", tuple(self.vehicles))
        kinds = [v.kind for v in self.vehicles]
        if "hdv" in kinds and "cav" in kinds[kinds.index("hdv"):]:
            raise ValueError("a Scene lists its CAVs first, then its HDVs")
        if self.n_cav == 0:
            raise ValueError("a Scene needs at least one CAV")

    @property
    def n_cav(self) -> int:
        return sum(v.kind == "cav" for v in self.vehicles)

    @property
    def n_hdv(self) -> int:
        return len(self.vehicles) - self.n_cav


def sample_scene(rng: np.random.Generator, mode: str, n_cav: int | None = None, lanes: int = 1) -> Scene:
    """Draw the start of an episode of traffic density ``mode`` on the road with ``lanes`` through lanes
    (see the module doc for the order)."""
    (c_lo, c_hi), (h_lo, h_hi) = density(mode, lanes)
    n = int(rng.choice(np.arange(c_lo, c_hi + 1))) if n_cav is None else int(n_cav)
    m = int(rng.choice(np.arange(h_lo, h_hi + 1)))
    spawn = SPAWN_BY_LANES[lanes]
    points = [pts.copy() for _, pts in spawn]
    placed = []
    for kind, count in (("cav", n), ("hdv", m)):
        counts = spawn_counts(count, [len(p) for p in points])
        for g in range(len(spawn)):
            chosen = rng.choice(points[g], counts[g], replace=False)
            placed += [(kind, spawn[g][0], s) for s in chosen]
            if kind == "cav":  # the HDVs draw from the points left
                points[g] = points[g][~np.isin(points[g], chosen)]
    speeds = rng.random(n + m) * 2 + 25
    noise = rng.random(n + m) * 3 - 1.5
    return Scene(tuple(VehicleSpec(kind, lane, float(s + noise[k]), float(speeds[k]))
                       for k, (kind, lane, s) in enumerate(placed)))


def cav(lane, s: float, speed: float = 25.0, target_speed: float | None = None) -> VehicleSpec:
    """A CAV for a hand-built :class:`Scene` (tests, notebooks)."""
    return VehicleSpec("cav", lane, float(s), float(speed), target_speed)


def hdv(lane, s: float, speed: float = 25.0, target_speed: float | None = None) -> VehicleSpec:
    """An HDV for a hand-built :class:`Scene`."""
    return VehicleSpec("hdv", lane, float(s), float(speed), target_speed)
