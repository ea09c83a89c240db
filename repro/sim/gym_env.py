"""Gymnasium view of the merge scenario: ``gymnasium.make("repro/Merge-v0", mode=..., backend=...)``.

The number of CAVs changes from episode to episode, so everything per agent is padded to the mode's
maximum (``scene.MAX_CAV_BY_LANES``): observation ``(max_cav, N, 5)`` float32 (N = 5; 8 with ``lanes=2``)
with zero rows for absent agents,
action ``MultiDiscrete([5] * max_cav)`` whose extra entries are ignored, and ``info["agents"]`` marks
the agents present.  The scalar reward is the global reward (mean over CAVs); the per-agent arrays of
the underlying :class:`~repro.sim.env.MergeEnv` are in ``info``, padded the same way (padded
``action_mask`` rows allow IDLE only, so a masked softmax never sees an empty row).
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces

from repro.scenario import MAX_CAV_BY_LANES
from repro.sim import make_env, rules


class MergeGymEnv(gymnasium.Env):
    """``reset(seed=None, options={"scene": Scene, "n_cav": int})``; ``step(action) -> (obs, global
    reward, terminated, truncated, info)``.  Keyword arguments other than ``mode`` and ``backend`` go to
    :func:`repro.sim.make_env` (``lanes``, ``reward``, ``w_c``, ``w_s``, ``w_h``, ``w_m``, ``w_l``, ``seed``,
    ``supervisor``: a supervisor object, e.g. ``repro.safety.make_supervisor(8)``)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(self, mode: str = "easy", backend: str = "fast", render_mode: str | None = None, **config):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported; use 'rgb_array' or None")
        self.render_mode = render_mode
        self.env = make_env(mode, backend=backend, render_mode=render_mode, **config)
        self.max_cav = MAX_CAV_BY_LANES[self.env.lanes][mode]
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.max_cav, self.env.obs_vehicles,
                                                              rules.OBS_FEATURES), np.float32)
        self.action_space = spaces.MultiDiscrete([rules.N_ACTIONS] * self.max_cav)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        obs, info = self.env.reset(seed=seed, scene=options.get("scene"), n_cav=options.get("n_cav"))
        return self._pad_obs(obs), self._pad_info(info)

    def step(self, action):
        a = np.asarray(action, dtype=np.int64).reshape(-1)
        n = self.env.n_cav
        if a.shape[0] < n:
            raise ValueError(f"expected at least {n} actions (one per CAV), got {a.shape[0]}")
        obs, rewards, terminated, truncated, info = self.env.step(a[:n])
        info["rewards"] = rewards  # the configured training reward per agent ("local" or "global")
        return self._pad_obs(obs), float(info["global_reward"]), terminated, truncated, self._pad_info(info)

    @property
    def supervisor_ms(self) -> float:
        """Wall time (ms) of the last step's supervisor decision (0.0 without one); not in ``info``, whose
        values are a function of the seed and the actions."""
        return self.env.supervisor_ms

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()

    # --- padding ---------------------------------------------------------------------------------------
    def _pad_obs(self, obs: np.ndarray) -> np.ndarray:
        out = np.zeros(self.observation_space.shape, np.float32)
        out[: obs.shape[0]] = obs
        return out

    def _pad_info(self, info: dict) -> dict:
        n = self.env.n_cav
        padded = {}
        for key, value in info.items():
            if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == n:
                full = np.zeros((self.max_cav, *value.shape[1:]), value.dtype)
                if key == "action_mask":
                    full[:, rules.IDLE] = True
                full[:n] = value
                value = full
            padded[key] = value
        padded["agents"] = np.arange(self.max_cav) < n
        padded["n_cav"] = n
        return padded
