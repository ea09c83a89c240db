"""PettingZoo view of a merge env: ``MergeParallelEnv(env)``; ``repro.envs.parallel_env(mode="hard", lanes=1,
tn=8)`` builds one with its env and supervisor.

Multi-agent libraries (BenchMARL, TorchRL, SuperSuit / Stable-Baselines3, RLlib) speak PettingZoo's
``ParallelEnv``; this is the :class:`~repro.sim.env.MergeEnv` behind it, nothing re-implemented:

- agents ``cav_0 .. cav_{K-1}`` (``possible_agents``, K = the density's largest CAV count); an episode has
  the first ``n_cav`` of them (the scene's CAVs in spawn order), so ``agents`` changes between resets;
- per agent: observation ``Box(-inf, inf, (N, 5), float32)`` (N = 5, 8 with two through lanes: the
  ego row absolute, the others relative, as the policy sees them), action ``Discrete(5)`` (LANE_LEFT,
  IDLE, LANE_RIGHT, FASTER, SLOWER);
- ``infos[agent]["action_mask"]`` (int8, 1 = valid; PettingZoo's convention, usable as
  ``action_space(agent).sample(mask=...)``): what the next action is chosen under.  A masked action is
  accepted and, like in the scenario itself, has no effect beyond what the meta-action allows;
- rewards by the configured ``reward`` ("local": the regional reward of paper Eq. 5, "global": the mean);
- one episode ends for every agent at once: ``terminations`` at a CAV crash or at the scenario's time
  limit (100 policy steps, terminal as in the authors' code, docs/deviations.md), ``truncations`` only
  when ``max_cycles`` < 100 cuts the episode short;
- with the safety supervisor on the env (``parallel_env(tn=...)``: T_n policy steps; ``supervisor_mode``
  "paper", the default, or "legacy", the authors' code) unsafe actions are replaced; ``infos[agent]`` then
  tells the ``proposed_action``, the ``executed_action`` and whether it was ``replaced``;
- ``render()`` returns an RGB frame of highway-env's viewer (``repro.sim.highway.MergeViewer``);
  ``state()`` a global view for centralised critics: every vehicle slot [presence, x/150, y/12, vx/45,
  vy/45, is_cav] in world coordinates, padded to the density's largest vehicle count.

``reset(seed=..., options={"scene": Scene, "n_cav": int})`` as the gymnasium view.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from repro.scenario import MAX_CAV_BY_LANES, MAX_VEHICLES_BY_LANES
from repro.sim import rules
from repro.sim.env import POLICY_STEPS, MergeEnv

STATE_FEATURES = 6  # presence, x, y, vx, vy (scaled as the observation's ego row), is_cav


def agent_name(i: int) -> str:
    return f"cav_{i}"


class MergeParallelEnv(ParallelEnv):
    """The merge env ``env`` (any backend, with or without its supervisor) as a PettingZoo ``ParallelEnv``
    (see the module doc); ``max_cycles`` < 100 truncates its episodes."""

    metadata = {"name": "repro_merge_v0", "render_modes": ["rgb_array"], "render_fps": 5, "is_parallelizable": True}

    def __init__(self, env: MergeEnv, max_cycles: int = POLICY_STEPS):
        if env.render_mode is not None and env.render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {env.render_mode!r} is not supported; use 'rgb_array' or None")
        self.env = env
        self.render_mode = env.render_mode
        self.max_cycles = int(max_cycles)
        self.possible_agents = [agent_name(i) for i in range(MAX_CAV_BY_LANES[env.lanes][env.mode])]
        self.agents: list[str] = []
        self._obs_space = spaces.Box(-np.inf, np.inf, (self.env.obs_vehicles, rules.OBS_FEATURES), np.float32)
        self._act_space = spaces.Discrete(rules.N_ACTIONS)
        self._max_vehicles = MAX_VEHICLES_BY_LANES[env.lanes][env.mode]
        self.state_space = spaces.Box(-np.inf, np.inf, (self._max_vehicles, STATE_FEATURES), np.float32)

    # one space object for every agent and call (PettingZoo's requirement; the agents are homogeneous)
    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Discrete:
        self._check_agent(agent)
        return self._act_space

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise KeyError(f"unknown agent {agent!r}; agents are {', '.join(self.possible_agents)}")

    @property
    def mode(self) -> str:
        return self.env.mode

    def reset(self, seed: int | None = None, options: dict | None = None):
        options = options or {}
        obs, info = self.env.reset(seed=seed, scene=options.get("scene"), n_cav=options.get("n_cav"))
        self.agents = [agent_name(i) for i in range(self.env.n_cav)]
        self._steps = 0
        return self._per_agent(obs), self._infos(info, first=True)

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError("step() after the episode ended; call reset()")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(f"actions for agents not in the episode: {sorted(unknown)}")
        missing = [a for a in self.agents if a not in actions]
        if missing:  # every CAV drives at every step: there is no "no-op" agent in this scenario
            raise ValueError(f"missing actions for {missing}")
        a = np.array([int(actions[name]) for name in self.agents], np.int64)
        obs, rewards, terminated, truncated, info = self.env.step(a)
        self._steps += 1
        truncated = truncated or (not terminated and self._steps >= self.max_cycles)
        agents = self.agents
        observations = self._per_agent(obs)
        out_rewards = {name: float(rewards[i]) for i, name in enumerate(agents)}
        terminations = dict.fromkeys(agents, bool(terminated))
        truncations = dict.fromkeys(agents, bool(truncated))
        infos = self._infos(info)
        if terminated or truncated:
            self.agents = []
        return observations, out_rewards, terminations, truncations, infos

    def render(self):
        if self.render_mode is None:
            return None
        return self.env.render()

    def state(self) -> np.ndarray:
        x, y, h, v, _, _, is_cav, _ = self.env.arrays()
        n = self.env.n
        out = np.zeros(self.state_space.shape, np.float32)
        out[:n, 0] = 1.0
        out[:n, 1] = x[:n] / rules.OBS_X_RANGE
        out[:n, 2] = y[:n] / rules.OBS_Y_RANGE
        out[:n, 3] = v[:n] * np.cos(h[:n]) / rules.OBS_V_RANGE
        out[:n, 4] = v[:n] * np.sin(h[:n]) / rules.OBS_V_RANGE
        out[:n, 5] = is_cav[:n]
        return out

    def close(self) -> None:
        self.env.close()

    # --- per-agent views ---------------------------------------------------------------------------
    def _per_agent(self, obs: np.ndarray) -> dict:
        return {name: obs[i].copy() for i, name in enumerate(self.agents)}

    def _infos(self, info: dict, first: bool = False) -> dict:
        mask = info["action_mask"].astype(np.int8)
        executed = info["executed_actions"]
        proposed = info.get("proposed_actions", executed)
        out = {}
        for i, name in enumerate(self.agents):
            out[name] = {
                "action_mask": mask[i].copy(),
                "agent_reward": float(info["agent_rewards"][i]),  # the CAV's own Eq. 1 reward
                "local_reward": float(info["local_rewards"][i]),
                "global_reward": info["global_reward"],
                "crashed": bool(info["crashed"][i]),
                "speed": float(info["speeds"][i]),
                "on_main_road": bool(info["on_main_road"][i]),
                "ramp_cav": bool(info["ramp_cav"][i]),
                "step": info["step"],
            }
            if not first:
                out[name]["proposed_action"] = int(proposed[i])
                out[name]["executed_action"] = int(executed[i])
                out[name]["replaced"] = bool(proposed[i] != executed[i])
        return out

