"""The fast backend: the merge scenario on arrays (numba), single and batched.

``FastMergeEnv`` has the same API, observations, rewards, masks and info as the highway backend (the
shared episode logic of :class:`repro.sim.env.MergeEnv`); its state is a
:class:`~repro.sim.state.TrafficState` that the safety supervisor clones and steps cheaply.  ``FastVecEnv``
steps many scenes in one compiled call.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from repro.scenario import MAX_CAV_BY_LANES, MAX_VEHICLES_BY_LANES, MODES, POLICY_STEPS
from repro.sim import dynamics as dyn
from repro.sim import road, rules
from repro.sim.env import DEFAULT_W_L, MergeEnv
from repro.sim.scene import Scene, sample_scene
from repro.sim.state import TrafficState


class FastMergeEnv(MergeEnv):
    """The merge env on arrays.  A step is one compiled call (:func:`_env_step`: meta-actions, sub-steps,
    observation, rewards, masks) writing into buffers the env owns; ``step`` copies them into the usual
    info dict, ``advance`` hands them out as they are (:class:`~repro.sim.env.StepResult`)."""

    backend = "fast"

    def __init__(self, mode: str = "easy", **config):
        import repro  # not at module level: the numba cache key follows module-level imports only

        repro.note_numba_compile()
        super().__init__(mode, **config)
        w = self.weights
        self._weights = np.array([w.w_c, w.w_s, w.w_h, w.w_m, w.w_l], np.float64)
        self._allocate(self.max_vehicles + 1, self.max_cav)
        self._viewer = None

    def _allocate(self, n_max: int, cav_max: int) -> None:
        """State and output buffers for scenes of up to ``n_max`` vehicles and ``cav_max`` CAVs."""
        c = max(cav_max, 1)
        self.state = TrafficState.empty(n_max)
        self._gain = np.ones((2, n_max))
        self._obs = np.zeros((c, self.obs_vehicles, rules.OBS_FEATURES), np.float32)
        self._out = np.zeros((3, c))  # per CAV: agent reward, local reward, speed
        self._mask_buf = np.zeros((c, rules.N_ACTIONS), np.bool_)

    def _place(self, scene: Scene) -> None:
        n, c = len(scene.vehicles), scene.n_cav
        if n > self.state.f.shape[1] or c > self._obs.shape[0]:
            self._allocate(max(n, self.state.f.shape[1]), max(c, self._obs.shape[0]))
        self.state.place(scene, self.lanes)

    def _simulate(self, actions: np.ndarray, stop_on_time: bool) -> None:
        dyn.policy_step(self.state.f, self.state.k, self.state.n, self.state.n_cav, actions, stop_on_time,
                        self._gain)

    def _simulate_commands(self, commands: np.ndarray, stop_on_time: bool) -> None:
        dyn.policy_step_commands(self.state.f, self.state.k, self.state.n, self.state.n_cav,
                                 np.ascontiguousarray(commands[:, 0]), np.ascontiguousarray(commands[:, 1]),
                                 stop_on_time, self._gain)

    # --- the step: one kernel call, outputs in the env's buffers ------------------------------------------
    def _observe(self, changed=None):
        """Observation and info of the current state (the shared rules, computed by the kernel).  ``changed``:
        who changed lanes on the step just simulated (r_l; None = nobody)."""
        st, nc = self.state, self.n_cav
        if changed is None:
            changed = np.zeros(nc, np.bool_)
        glob = _observe_state(st.f, st.k, st.n, nc, self._weights, changed, self._obs, self._out, self._mask_buf)
        self._mask = self._mask_buf[:nc]
        return self._obs[:nc].copy(), self._info(float(glob))

    def _info(self, glob: float) -> dict:
        nc, k = self.n_cav, self.state.k
        return {
            "action_mask": self._mask_buf[:nc].copy(),
            "agent_rewards": self._out[0, :nc].copy(),
            "local_rewards": self._out[1, :nc].copy(),
            "global_reward": glob,
            "crashed": k[dyn.CRASHED, :nc].astype(np.bool_),
            "speeds": self._out[2, :nc].copy(),
            "executed_actions": self.last_executed.copy(),
            "on_main_road": road.IS_MAIN[k[dyn.LANE, :nc]],
            "ramp_cav": self._ramp_cav.copy(),
            "step": self.steps,
        }

    def _advance(self, actions):
        """The transition of ``step``: (executed actions, proposed, the supervisor's decision time in ms or None,
        terminated by a CAV crash, global reward); the observation, rewards and masks land in the buffers."""
        a = self._check_actions(actions)
        proposed, sup = a, None
        if self.supervisor is not None:
            a, sup = self.supervisor.step(self, a)
        self.steps += 1
        self.supervisor_ms = 0.0 if sup is None else sup
        st = self.state
        crashed, glob = _env_step(st.f, st.k, st.n, st.n_cav, a, self.steps >= POLICY_STEPS, self._gain,
                                  self._weights, self._obs, self._out, self._mask_buf)
        self.last_executed = a
        return a, proposed, sup, crashed or self.steps >= POLICY_STEPS, glob

    def _reward(self, glob: float) -> np.ndarray:
        nc = self.n_cav
        return self._out[1, :nc] if self.reward_type == "local" else np.full(nc, glob)

    def step(self, actions):
        a, proposed, sup, terminated, glob = self._advance(actions)
        info = self._info(float(glob))
        info["proposed_actions"] = proposed.copy()
        if sup is not None:
            info["executed_actions"] = a.copy()
            info["interventions"] = a != proposed
        return self._obs[: self.n_cav].copy(), self._reward(glob).copy(), terminated, False, info

    def advance(self, actions):
        a, proposed, sup, terminated, glob = self._advance(actions)
        nc, r = self.n_cav, self._result
        r.obs, r.reward, r.action_mask = self._obs[:nc], self._reward(glob), self._mask_buf[:nc]
        r.global_reward, r.speeds, r.executed, r.terminated = float(glob), self._out[2, :nc], a, terminated
        r.interventions, r.supervisor_ms = (None, 0.0) if sup is None else (a != proposed, sup)
        return r

    def cav_flags(self):
        k, nc = self.state.k, self.n_cav
        return k[dyn.CRASHED, :nc].astype(np.bool_), road.IS_MAIN[k[dyn.LANE, :nc]]

    def arrays(self):
        f, k = self.state.f, self.state.k
        return (f[dyn.X], f[dyn.Y], f[dyn.H], f[dyn.V], k[dyn.LANE], k[dyn.CRASHED].astype(np.bool_),
                k[dyn.CAV].astype(np.bool_), k[dyn.SIDX])

    def traffic_state(self) -> TrafficState:
        """The live state (the supervisor clones it before predicting)."""
        return self.state

    def render(self):
        """RGB frame through highway-env's viewer, drawn from this state (see repro.sim.highway)."""
        from repro.sim.highway import render_state

        self._viewer, frame = render_state(self._viewer, self.vehicle_states(), self.lanes)
        return frame


@njit(cache=True)
def _observe_state(f, k, n, n_cav, weights, changed, obs, out, mask):
    """The shared rules on the state (f, k), in place: observations ``obs[:n_cav]``, ``out`` rows [agent
    reward, local reward, speed], action masks ``mask[:n_cav]``; returns the global reward.  ``changed``: who
    changed lanes on the step just simulated (r_l)."""
    x, y, h, v = f[dyn.X], f[dyn.Y], f[dyn.H], f[dyn.V]
    lane = k[dyn.LANE]
    rules._observe_into(x, y, h, v, lane, n, n_cav, obs, np.empty(n, np.int64), np.empty((3, n)))
    glob = rules.rewards_into(x, y, v, lane, k[dyn.CRASHED], k[dyn.CAV], n, n_cav, weights[0], weights[1],
                              weights[2], weights[3], weights[4], changed, out[0], out[1])
    rules.action_masks_into(x, y, lane, k[dyn.SIDX], n_cav, mask)
    for i in range(n_cav):
        out[2, i] = v[i]
    return glob


@njit(cache=True)
def _env_step(f, k, n, n_cav, actions, stop_on_time, gain, weights, obs, out, mask):
    """One policy step of a single scene and its observation (``_observe_state``), with ``mask`` on entry
    the masks the actions were chosen under (r_l: the valid lane changes among them).  Returns (a CAV
    crashed, global reward)."""
    changed = np.zeros(n_cav, np.bool_)
    if weights[4] != 0.0:  # w_l
        rules.lane_change_into(actions, mask, n_cav, changed)
    dyn.policy_step(f, k, n, n_cav, actions, stop_on_time, gain)
    glob = _observe_state(f, k, n, n_cav, weights, changed, obs, out, mask)
    return dyn.cav_crashed(k, n_cav), glob


# --- batched ---------------------------------------------------------------------------------------
@njit(cache=True)
def _vec_step(f, k, n, n_cav, steps, actions, gain, weights, obs, rew_agent, rew_local, rew_global, mask,
              done, crashed_out, speed_out):
    w_c, w_s, w_h, w_m, w_l = weights[0], weights[1], weights[2], weights[3], weights[4]
    cand = np.empty(f.shape[2], np.int64)
    scratch = np.empty((3, f.shape[2]))
    changed = np.zeros(mask.shape[1], np.bool_)
    for e in range(f.shape[0]):
        steps[e] += 1
        fe, ke = f[e], k[e]
        if w_l != 0.0:  # r_l: valid lane changes under the masks the actions were chosen with
            rules.lane_change_into(actions[e], mask[e], n_cav[e], changed)
        dyn.policy_step(fe, ke, n[e], n_cav[e], actions[e], steps[e] >= POLICY_STEPS, gain)
        _vec_observe_scene(e, fe, ke, n[e], n_cav[e], w_c, w_s, w_h, w_m, w_l, changed, obs, rew_agent, rew_local,
                           rew_global, mask, crashed_out, speed_out, cand, scratch)
        done[e] = dyn.cav_crashed(ke, n_cav[e]) or steps[e] >= POLICY_STEPS


@njit(cache=True)
def _vec_observe(e, fe, ke, n, nc, w_c, w_s, w_h, w_m, w_l, obs, rew_agent, rew_local, rew_global, mask,
                 crashed_out, speed_out):
    """Observation, rewards (nobody changed lanes: a reset), masks, crash flags and speeds of scene e,
    written in place (rows past the scene's CAV count zeroed)."""
    _vec_observe_scene(e, fe, ke, n, nc, w_c, w_s, w_h, w_m, w_l, np.zeros(mask.shape[1], np.bool_), obs,
                       rew_agent, rew_local, rew_global, mask, crashed_out, speed_out,
                       np.empty(fe.shape[1], np.int64), np.empty((3, fe.shape[1])))


@njit(cache=True)
def _vec_observe_scene(e, fe, ke, n, nc, w_c, w_s, w_h, w_m, w_l, changed, obs, rew_agent, rew_local, rew_global,
                       mask, crashed_out, speed_out, cand, scratch):
    x, y, h, v = fe[dyn.X], fe[dyn.Y], fe[dyn.H], fe[dyn.V]
    lane, crashed, is_cav, sidx = ke[dyn.LANE], ke[dyn.CRASHED], ke[dyn.CAV], ke[dyn.SIDX]
    rules._observe_into(x, y, h, v, lane, n, nc, obs[e], cand, scratch)
    rew_global[e] = rules.rewards_into(x, y, v, lane, crashed, is_cav, n, nc, w_c, w_s, w_h, w_m, w_l, changed,
                                       rew_agent[e], rew_local[e])
    rules.action_masks_into(x, y, lane, sidx, nc, mask[e])
    for i in range(nc):
        crashed_out[e, i] = crashed[i] != 0
        speed_out[e, i] = v[i]
    for i in range(nc, obs.shape[1]):
        obs[e, i] = 0.0
        mask[e, i] = False
        rew_agent[e, i] = 0.0
        rew_local[e, i] = 0.0
        crashed_out[e, i] = False
        speed_out[e, i] = 0.0


class FastVecEnv:
    """``n_envs`` independent merge scenes stepped in one compiled call, padded to the mode's maximum
    CAV count (``agents`` marks the real ones).

    ``reset(seed)`` seeds env e's episodes with ``SeedSequence([seed, e, episode])``; ``step(actions)``
    (n_envs, max_cav) returns padded arrays and resets every finished scene automatically (the returned
    observation of a finished scene is its first observation of the next episode; ``done`` and the
    rewards are those of the finished step).
    """

    def __init__(self, n_envs: int, mode: str = "easy", reward: str = "local", w_c: float = 200.0,
                 w_s: float = 1.0, w_h: float = 4.0, w_m: float = 4.0, lanes: int = 1, w_l: float | None = None):
        road.road_spec(lanes)
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        self.n_envs, self.mode, self.reward_type, self.lanes = n_envs, mode, reward, int(lanes)
        self.max_cav, n_max = MAX_CAV_BY_LANES[self.lanes][mode], MAX_VEHICLES_BY_LANES[self.lanes][mode] + 1
        self.f = np.zeros((n_envs, dyn.NF, n_max))
        self.k = np.zeros((n_envs, dyn.NK, n_max), np.int64)
        self.n = np.zeros(n_envs, np.int64)
        self.n_cav = np.zeros(n_envs, np.int64)
        self.steps = np.zeros(n_envs, np.int64)
        self.episode = np.zeros(n_envs, np.int64)
        self.gain = np.ones((2, n_max))
        w_l = DEFAULT_W_L[self.lanes] if w_l is None else float(w_l)
        self.weights = np.array([w_c, w_s, w_h, w_m, w_l], np.float64)
        e, c = n_envs, self.max_cav
        self.obs = np.zeros((e, c, rules.OBS_VEHICLES_BY_LANES[self.lanes], rules.OBS_FEATURES), np.float32)
        self.rew_agent, self.rew_local = np.zeros((e, c)), np.zeros((e, c))
        self.rew_global = np.zeros(e)
        self.mask = np.zeros((e, c, rules.N_ACTIONS), np.bool_)
        self.done = np.zeros(e, np.bool_)
        self.crashed, self.speeds = np.zeros((e, c), np.bool_), np.zeros((e, c))
        self.seed = 0

    def _reset_one(self, e: int) -> None:
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, e, int(self.episode[e])]))
        scene = sample_scene(rng, self.mode, lanes=self.lanes)
        st = TrafficState(self.f[e], self.k[e], 0, 0)
        st.place(scene, self.lanes)
        self.n[e], self.n_cav[e], self.steps[e] = st.n, st.n_cav, 0
        self.episode[e] += 1
        w = self.weights
        _vec_observe(e, self.f[e], self.k[e], st.n, st.n_cav, w[0], w[1], w[2], w[3], w[4], self.obs,
                     self.rew_agent, self.rew_local, self.rew_global, self.mask, self.crashed, self.speeds)

    @property
    def agents(self) -> np.ndarray:
        return np.arange(self.max_cav)[None, :] < self.n_cav[:, None]

    def reset(self, seed: int = 0):
        self.seed = int(seed)
        self.episode[:] = 0
        for e in range(self.n_envs):
            self._reset_one(e)
        return self.obs.copy(), {"action_mask": self.mask.copy(), "agents": self.agents}

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.int64).reshape(self.n_envs, self.max_cav)
        _vec_step(self.f, self.k, self.n, self.n_cav, self.steps, a, self.gain, self.weights, self.obs,
                  self.rew_agent, self.rew_local, self.rew_global, self.mask, self.done, self.crashed,
                  self.speeds)
        rewards = self.rew_local.copy() if self.reward_type == "local" else \
            np.repeat(self.rew_global[:, None], self.max_cav, 1) * self.agents
        info = {"agent_rewards": self.rew_agent.copy(), "global_reward": self.rew_global.copy(),
                "crashed": self.crashed.copy(), "speeds": self.speeds.copy(), "agents": self.agents}
        done = self.done.copy()
        for e in np.flatnonzero(done):
            self._reset_one(int(e))
        info["action_mask"] = self.mask.copy()
        return self.obs.copy(), rewards, done, info
