"""The traffic state as arrays: what the fast backend steps, what both backends export
(``MergeEnv.traffic_state()``) and what the safety supervisor predicts from."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from repro.sim import dynamics as dyn
from repro.sim import road
from repro.sim.scene import Scene


@dataclass
class TrafficState:
    """One scene's vehicles as arrays (see :mod:`repro.sim.dynamics` for the layout)."""

    f: np.ndarray
    k: np.ndarray
    n: int
    n_cav: int

    @classmethod
    def empty(cls, n_max: int) -> TrafficState:
        return cls(np.zeros((dyn.NF, n_max)), np.zeros((dyn.NK, n_max), np.int64), 0, 0)

    def clone(self) -> TrafficState:
        return TrafficState(self.f.copy(), self.k.copy(), self.n, self.n_cav)

    def place(self, scene: Scene, lanes: int = 1) -> None:
        """Put the scene's vehicles on the road with ``lanes`` through lanes."""
        v = scene.vehicles
        self.n, self.n_cav = len(v), scene.n_cav
        spec = road.road_spec(lanes)
        lane = np.array([spec.lane_code(s.lane) for s in v], np.int64)
        s = np.array([s.s for s in v], np.float64)
        speed = np.array([s.speed for s in v], np.float64)
        target = np.array([s.speed if s.target_speed is None else s.target_speed for s in v], np.float64)
        is_cav = np.array([s.kind == "cav" for s in v], np.int64)
        dyn.place(self.f, self.k, lane, s, speed, target, is_cav)

    def step(self, actions: np.ndarray, stop_on_time: bool = False, gain: np.ndarray | None = None) -> int:
        """Advance one policy step in place; returns the number of sub-steps simulated."""
        if gain is None:
            gain = np.ones((2, self.f.shape[1]))
        return dyn.policy_step(self.f, self.k, self.n, self.n_cav, np.asarray(actions, np.int64),
                               stop_on_time, gain)

    def step_commands(self, commands: np.ndarray, stop_on_time: bool = False, gain: np.ndarray | None = None) -> int:
        """Advance one policy step in place with the CAVs on continuous commands, (n_cav, 2) rows of
        [acceleration m/s^2, steering rad] held over the sub-steps; returns the sub-steps simulated."""
        if gain is None:
            gain = np.ones((2, self.f.shape[1]))
        c = np.ascontiguousarray(commands, np.float64).reshape(self.n_cav, 2)
        return dyn.policy_step_commands(self.f, self.k, self.n, self.n_cav, c[:, 0].copy(), c[:, 1].copy(),
                                        stop_on_time, gain)
