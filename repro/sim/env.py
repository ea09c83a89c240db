"""The multi-agent merge environment: what both backends share.

A backend only moves vehicles: it places a :class:`~repro.sim.scene.Scene` and advances one policy step
(3 sub-steps of 1/15 s, stopping early on a terminal sub-step).  Everything an agent sees or is scored
on (observation, rewards, masks, termination, info) is computed here, from the flat vehicle arrays the
backend exposes, by the rule functions of :mod:`repro.sim.rules`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from repro.scenario import (  # noqa: F401  (re-exported: the env's clock)
    DT,
    MAX_CAV_BY_LANES,
    MAX_VEHICLES_BY_LANES,
    MODES,
    POLICY_FREQUENCY,
    POLICY_STEPS,
    SCENE_FEATURES,
    SIM_FREQUENCY,
    SUBSTEPS,
)
from repro.sim import dynamics as dyn
from repro.sim import road, rules
from repro.sim.scene import Scene, sample_scene
from repro.sim.state import TrafficState

# Lane-change weight w_l when not given: the single through-lane reward has no r_l (paper Eq. 1), the
# multiple through-lane one weighs it 2 (DECISIONS.md §6, as coded).
DEFAULT_W_L = {1: 0.0, 2: 2.0}


class Supervisor(Protocol):
    """What an env hands its CAVs' proposed actions to before executing them: the safety supervisor
    (:mod:`repro.safety` implements it, in its "paper" and "legacy" modes; docs/supervisor.md).  It reads the
    env only through what :class:`MergeEnv` declares for it: :meth:`MergeEnv.traffic_state`, ``env.rng`` (its
    random draws) and ``env.last_executed`` (the previous step's executed actions); its scratch is its own."""

    tn: int  # the horizon T_n, in policy steps
    mode: str  # "paper" | "legacy"

    def step(self, env: MergeEnv, proposed: np.ndarray) -> tuple[np.ndarray, float]:
        """(executed actions int64 (n_cav,), decision time in ms) for the proposals ``proposed`` (int64
        (n_cav,)) on the env's current state."""


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the per-agent reward (paper Eq. 1; reference-code.md §4.1; w_l: §V-G's lane-change cost)."""

    w_c: float = 200.0
    w_s: float = 1.0
    w_h: float = 4.0
    w_m: float = 4.0
    w_l: float = 0.0


class StepResult:
    """What a training loop reads after :meth:`MergeEnv.advance`: one object per env, refilled in place by
    every step.  Its arrays are the env's own buffers (fast backend): read or copy them before the next step.

    ``obs`` (n_cav, N, 5) float32, ``reward`` (n_cav,) the training reward, ``action_mask`` (n_cav, 5) the
    masks of the new state, ``global_reward``, ``speeds`` (n_cav,), ``executed`` (n_cav,) the executed
    actions, ``interventions`` (bool per CAV, None without a supervisor), ``supervisor_ms`` (the wall time of the
    step's supervisor decision, also ``env.supervisor_ms``), ``terminated``.
    """

    __slots__ = ("obs", "reward", "action_mask", "global_reward", "speeds", "executed", "interventions",
                 "supervisor_ms", "terminated")

    def __init__(self):
        self.obs = self.reward = self.action_mask = self.speeds = self.executed = self.interventions = None
        self.global_reward = self.supervisor_ms = 0.0
        self.terminated = False


class MergeEnv(ABC):
    """On-ramp merge with ``n_cav`` learning agents (the CAVs) among IDM/MOBIL HDVs, on the road with
    ``lanes`` through lanes (1: the paper's main scenario; 2: §V-G).

    ``reset(seed=None, scene=None) -> (obs, info)``; ``step(actions) -> (obs, rewards, terminated,
    truncated, info)`` with ``obs`` (n_cav, N, 5) float32 (N = 5 vehicles, 8 with two through lanes) and
    ``rewards`` (n_cav,) the training reward (regional "local" reward, or the global mean with
    ``reward="global"``).  ``supervisor`` (a :class:`Supervisor`, None = off; ``repro.envs.make_env(...,
    tn=...)`` builds one) replaces unsafe proposals before each step.  ``w_l`` (None = 0 for one
    through lane, 2 for two) weighs the lane-change cost r_l = -1 of a CAV whose executed action is a valid
    LANE_LEFT / LANE_RIGHT.  ``advance(actions)``
    is ``step`` for training loops: the same transition, no info dict (a :class:`StepResult`).
    """

    backend: str = ""

    def __init__(self, mode: str = "easy", reward: str = "local", w_c: float = 200.0, w_s: float = 1.0,
                 w_h: float = 4.0, w_m: float = 4.0, supervisor: Supervisor | None = None, seed=None,
                 render_mode: str | None = "rgb_array", lanes: int = 1, w_l: float | None = None):
        self.road_spec = road.road_spec(lanes)
        self.lanes = int(lanes)
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")
        if reward not in ("local", "global"):
            raise ValueError(f"unknown reward {reward!r}; choose 'local' or 'global'")
        self.mode = mode
        self.reward_type = reward
        w_l = DEFAULT_W_L[self.lanes] if w_l is None else float(w_l)
        self.weights = RewardWeights(float(w_c), float(w_s), float(w_h), float(w_m), w_l)
        self.obs_vehicles = rules.OBS_VEHICLES_BY_LANES[self.lanes]
        self.max_cav = MAX_CAV_BY_LANES[self.lanes][mode]
        self.max_vehicles = MAX_VEHICLES_BY_LANES[self.lanes][mode]
        self.supervisor = supervisor
        self.render_mode = render_mode
        self.rng = np.random.default_rng(seed)
        self.steps = 0
        # wall time (ms) of the last step's supervisor decision, 0.0 without one: an attribute, not in ``info``
        # (a wall-clock value would make two identical steps' infos differ: gymnasium's determinism check)
        self.supervisor_ms = 0.0
        self.n = self.n_cav = 0
        self.scene: Scene | None = None
        self.last_executed = np.zeros(0, np.int64)
        self._mask = np.zeros((0, rules.N_ACTIONS), np.bool_)  # the masks the next actions are chosen under
        self._result = StepResult()

    # --- what a backend provides -----------------------------------------------------------------
    @abstractmethod
    def _place(self, scene: Scene) -> None:
        """Put the scene's vehicles on the road (CAVs first)."""

    @abstractmethod
    def _simulate(self, actions: np.ndarray, stop_on_time: bool) -> None:
        """Advance one policy step: meta-actions once, then up to 3 sub-steps, stopping after a sub-step
        where a CAV crashed (or after the first one when ``stop_on_time``)."""

    def _simulate_commands(self, commands: np.ndarray, stop_on_time: bool) -> None:
        """Advance one policy step with the CAVs on continuous [acceleration, steering] commands held over
        the sub-steps (same early stops as ``_simulate``).  Only the fast backend provides it."""
        raise NotImplementedError(f"the {self.backend} backend has no continuous-command path; use backend='fast'")

    @abstractmethod
    def arrays(self) -> tuple:
        """(x, y, heading, speed, lane, crashed, is_cav, speed_index) of all vehicles, CAVs first."""

    @abstractmethod
    def traffic_state(self) -> TrafficState:
        """The vehicles in the array layout of :mod:`repro.sim.dynamics`, CAVs first: what the supervisor
        predicts from (the live state on the fast backend, a snapshot on the highway one; copy it before
        changing it)."""

    @property
    def tn(self) -> int | None:
        """The supervisor's horizon T_n (policy steps), None without a supervisor."""
        return None if self.supervisor is None else self.supervisor.tn

    # --- the shared episode logic ------------------------------------------------------------------
    def reset(self, seed=None, scene: Scene | None = None, n_cav: int | None = None):
        """Start an episode: the given ``scene``, or one sampled from the env's generator (re-seeded
        with ``seed`` when given; ``n_cav`` fixes the CAV count as the evaluation protocol does)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        if scene is None:
            scene = sample_scene(self.rng, self.mode, n_cav, self.lanes)
        codes = [self.road_spec.lane_code(v.lane) for v in scene.vehicles]  # ValueError: not on this road
        self.scene = scene
        self.n, self.n_cav = len(scene.vehicles), scene.n_cav
        self.steps = 0
        self.last_executed = np.full(self.n_cav, rules.IDLE, np.int64)
        self._place(scene)
        self._ramp_cav = ~road.IS_MAIN[np.array(codes[: self.n_cav], np.int64)]  # spawned off the main road
        obs, info = self._observe()
        return obs, info

    def _check_actions(self, actions) -> np.ndarray:
        """The actions as a fresh int64 array, one per CAV in 0..4 (ValueError otherwise)."""
        a = np.asarray(actions).astype(np.int64, copy=True).reshape(-1)
        if a.shape[0] != self.n_cav:
            raise ValueError(f"expected {self.n_cav} actions (one per CAV), got {a.shape[0]}")
        if not dyn.valid_actions(a):
            raise ValueError(f"actions must be in 0..{rules.N_ACTIONS - 1}, got {a.tolist()}")
        return a

    def step(self, actions):
        a = self._check_actions(actions)
        proposed = a.copy()
        ms = None
        if self.supervisor is not None:
            a, ms = self.supervisor.step(self, a)
        self.steps += 1
        changed = rules.lane_changes(a, self._mask, self.n_cav) if self.weights.w_l != 0.0 else None
        self._simulate(a, self.steps >= POLICY_STEPS)
        self.last_executed = a
        obs, info = self._observe(changed)
        info["proposed_actions"] = proposed
        info["executed_actions"] = a.copy()
        self.supervisor_ms = 0.0 if ms is None else ms
        if ms is not None:
            info["interventions"] = a != proposed
        return self._outcome(obs, info)

    def advance(self, actions) -> StepResult:
        """``step(actions)`` for a training loop: the same transition (and the same draws), its outcome in the
        env's :class:`StepResult` (refilled by every step) instead of an info dict.  Here built from
        ``step``; the fast backend fills it from its kernel's buffers without a dict."""
        obs, reward, terminated, _, info = self.step(actions)
        r = self._result
        r.obs, r.reward, r.action_mask, r.terminated = obs, reward, info["action_mask"], terminated
        r.global_reward, r.speeds, r.executed = info["global_reward"], info["speeds"], info["executed_actions"]
        r.interventions, r.supervisor_ms = info.get("interventions"), self.supervisor_ms
        return r

    def cav_flags(self) -> tuple[np.ndarray, np.ndarray]:
        """(crashed, on the main road) per CAV on the current state (``info["crashed"]``,
        ``info["on_main_road"]``)."""
        _, _, _, _, lane, crashed, _, _ = self.arrays()
        return crashed[: self.n_cav].copy(), road.IS_MAIN[lane[: self.n_cav]]

    @property
    def ramp_cav(self) -> np.ndarray:
        """Per CAV: spawned off the main road (``info["ramp_cav"]``)."""
        return self._ramp_cav.copy()

    def step_commands(self, commands):
        """One policy step with every CAV on a continuous command instead of a meta-action: ``commands``
        (n_cav, 2) rows of [acceleration m/s^2, steering rad], held over the 3 sub-steps and clipped to the
        vehicle's limits (``dynamics.COMMAND_ACC_MAX``, ``COMMAND_STEER_MAX``).  HDVs, collisions,
        observation, rewards and termination are those of :meth:`step`; no supervisor (it checks
        meta-actions).  ``info["executed_actions"]`` keeps the last meta-actions (IDLE at the start)."""
        if self.supervisor is not None:
            raise ValueError("step_commands: the safety supervisor checks meta-actions; build the env without it")
        c = np.asarray(commands, np.float64).reshape(-1, 2) if np.size(commands) else np.zeros((0, 2))
        if c.shape[0] != self.n_cav:
            raise ValueError(f"expected {self.n_cav} commands (one [acceleration, steering] row per CAV), "
                             f"got {c.shape[0]}")
        if not np.all(np.isfinite(c)):
            raise ValueError(f"commands must be finite, got {c.tolist()}")
        self.steps += 1
        self._simulate_commands(np.ascontiguousarray(c), self.steps >= POLICY_STEPS)
        obs, info = self._observe()
        info["commands"] = c.copy()
        return self._outcome(obs, info)

    def _outcome(self, obs, info):
        terminated = bool(info["crashed"].any() or self.steps >= POLICY_STEPS)
        reward = info["local_rewards"] if self.reward_type == "local" else np.full(self.n_cav,
                                                                                     info["global_reward"])
        return obs, reward, terminated, False, info

    def _observe(self, changed=None):
        """Observation and info of the current state; ``changed``: who changed lanes on the step just
        simulated (r_l; None = nobody).  (Every argument of the compiled rules is passed explicitly:
        numba's dispatcher is slower on omitted default arguments.)"""
        x, y, h, v, lane, crashed, is_cav, sidx = self.arrays()
        n, nc, w = self.n, self.n_cav, self.weights
        obs = rules.observe(x, y, h, v, lane, n, nc, self.obs_vehicles)
        if changed is None:
            agent, local, glob = rules.rewards(x, y, v, lane, crashed, is_cav, n, nc, w.w_c, w.w_s, w.w_h, w.w_m)
        else:
            agent, local, glob = rules.rewards_lane_changes(x, y, v, lane, crashed, is_cav, n, nc, w.w_c, w.w_s,
                                                            w.w_h, w.w_m, w.w_l, changed)
        self._mask = rules.action_masks(x, y, lane, sidx, nc)  # what the next actions are chosen under (r_l)
        info = {
            "action_mask": self._mask,
            "agent_rewards": agent,
            "local_rewards": local,
            "global_reward": float(glob),
            "crashed": crashed[:nc].copy(),
            "speeds": v[:nc].copy(),
            "executed_actions": self.last_executed.copy(),
            "on_main_road": road.IS_MAIN[lane[:nc]],
            "ramp_cav": self._ramp_cav.copy(),
            "step": self.steps,
        }
        return obs, info

    # --- inspection ----------------------------------------------------------------------------------
    def vehicle_states(self) -> list[dict]:
        """Every vehicle's state, CAVs first in spawn order."""
        x, y, h, v, lane, crashed, is_cav, _ = self.arrays()
        return [
            {"kind": "cav" if is_cav[i] else "hdv", "x": float(x[i]), "y": float(y[i]),
             "heading": float(h[i]), "speed": float(v[i]), "lane": road.LANE_TABLE[int(lane[i])].index,
             "crashed": bool(crashed[i])}
            for i in range(self.n)
        ]

    def scene_state(self) -> np.ndarray:
        """Every vehicle of the scene, the global state a centralised critic sees: (max_vehicles, 6) float32 rows
        [presence, is_cav, x, y, vx, vy], CAVs first in spawn order, then HDVs, positions and velocities
        absolute and normalised as the observation's ego row (x/150, y/12, v/45); zero rows pad the scene to
        the density's largest vehicle count (:attr:`max_vehicles`)."""
        x, y, h, v, _, _, is_cav, _ = self.arrays()
        n = self.n
        out = np.zeros((self.max_vehicles, SCENE_FEATURES), np.float32)
        out[:n, 0] = 1.0
        out[:n, 1] = is_cav[:n]
        out[:n, 2] = x[:n] / rules.OBS_X_RANGE
        out[:n, 3] = y[:n] / rules.OBS_Y_RANGE
        out[:n, 4] = v[:n] * np.cos(h[:n]) / rules.OBS_V_RANGE
        out[:n, 5] = v[:n] * np.sin(h[:n]) / rules.OBS_V_RANGE
        return out

    def action_mask(self) -> np.ndarray:
        x, y, h, v, lane, crashed, is_cav, sidx = self.arrays()
        return rules.action_masks(x, y, lane, sidx, self.n_cav)

    def close(self) -> None:  # noqa: B027 - nothing to release by default; the highway viewer overrides it
        return None

