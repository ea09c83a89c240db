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
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from repro.sim.road import LANE_CODE

MODES = ("easy", "medium", "hard")
# Densities (reference-code.md §1.2): inclusive ranges of CAV and HDV counts.
DENSITY = {
    "easy": ((1, 3), (1, 3)),
    "medium": ((2, 4), (2, 4)),
    "hard": ((4, 6), (3, 5)),
}
MAX_CAV = {m: DENSITY[m][0][1] for m in MODES}
MAX_VEHICLES = {m: DENSITY[m][0][1] + DENSITY[m][1][1] for m in MODES}
MAIN_SPAWN = np.array([10.0, 50.0, 90.0, 130.0, 170.0, 210.0])
RAMP_SPAWN = np.array([5.0, 45.0, 85.0, 125.0, 165.0, 205.0])
MAIN_LANE = ("a", "b", 0)
RAMP_LANE = ("j", "k", 0)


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
        if tuple(self.lane) not in LANE_CODE:
            raise ValueError(f"unknown lane {self.lane!r}; lanes are {sorted(LANE_CODE)}")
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


def sample_scene(rng: np.random.Generator, mode: str, n_cav: int | None = None) -> Scene:
    """Draw the start of an episode of traffic density ``mode`` (see the module doc for the order)."""
    (c_lo, c_hi), (h_lo, h_hi) = DENSITY[mode]
    n = int(rng.choice(np.arange(c_lo, c_hi + 1))) if n_cav is None else int(n_cav)
    m = int(rng.choice(np.arange(h_lo, h_hi + 1)))
    main, ramp = MAIN_SPAWN.copy(), RAMP_SPAWN.copy()
    cav_main = rng.choice(main, n // 2, replace=False)
    cav_ramp = rng.choice(ramp, n - n // 2, replace=False)
    main = main[~np.isin(main, cav_main)]
    ramp = ramp[~np.isin(ramp, cav_ramp)]
    hdv_main = rng.choice(main, m // 2, replace=False)
    hdv_ramp = rng.choice(ramp, m - m // 2, replace=False)
    speeds = rng.random(n + m) * 2 + 25
    noise = rng.random(n + m) * 3 - 1.5
    placed = [("cav", MAIN_LANE, s) for s in cav_main] + [("cav", RAMP_LANE, s) for s in cav_ramp]
    placed += [("hdv", MAIN_LANE, s) for s in hdv_main] + [("hdv", RAMP_LANE, s) for s in hdv_ramp]
    return Scene(tuple(VehicleSpec(kind, lane, float(s + noise[k]), float(speeds[k]))
                       for k, (kind, lane, s) in enumerate(placed)))


def cav(lane, s: float, speed: float = 25.0, target_speed: float | None = None) -> VehicleSpec:
    """A CAV for a hand-built :class:`Scene` (tests, notebooks)."""
    return VehicleSpec("cav", lane, float(s), float(speed), target_speed)


def hdv(lane, s: float, speed: float = 25.0, target_speed: float | None = None) -> VehicleSpec:
    """An HDV for a hand-built :class:`Scene`."""
    return VehicleSpec("hdv", lane, float(s), float(speed), target_speed)
