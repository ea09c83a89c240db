"""The MPC benchmark of Table III (paper §V-D and Appendix; DECISIONS.md §5): evaluation only.

Every policy step (0.2 s) each CAV solves a nonlinear program (CasADi + IPOPT) over ``horizon`` control
intervals for its continuous (acceleration, steering) commands and applies the first one
(``MergeEnv.step_commands``, fast backend).  The formulation, every weight and the measured numbers are in
docs/mpc.md; the model pieces are in :mod:`repro.algos.mpc_model`.

Choices (the authors published no MPC, so these are the project's own):

- **One NLP per CAV, in priority order** (the supervisor's p_m + p_d + p_h without the noise, highest
  first), not one joint NLP: each NLP stays small and of fixed size (2 N variables), its cost grows
  linearly with the CAV count, and one hard sub-problem cannot stall the others.  A CAV sees the
  higher-priority CAVs' plans of this step and the lower-priority CAVs' plans of the previous step.
- **Other vehicles predicted by the simulator's own numba dynamics**, rolled forward on a copy of the
  state with every CAV on its (current best) plan: HDVs follow IDM + MOBIL re-evaluated every sub-step,
  i.e. they react to the CAVs' plans.  MOBIL is a discrete decision and IDM's leader search is
  combinatorial, neither fits a smooth NLP; one definition of the HDV model also keeps the mismatch to
  what the paper names (the HDVs' noise and the others' re-planning), not to a second implementation.
- **The run seed** seeds the MPC's prediction noise: every HDV's predicted acceleration and steering are
  scaled by a factor drawn per decision from U[1 - prediction_noise, 1 + prediction_noise] (the paper's
  5 % model uncertainty, as in the supervisor's predictor), from ``SeedSequence([seed, test seed])``.  The
  simulation itself stays deterministic; with ``prediction_noise = 0`` every seed gives the same run.
- The test writes the mean MPC decision time per step (ms, all CAVs of the step) in the ``supervisor_ms``
  column (the decision time the tables report); ``interventions`` is 0.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from repro import runs
from repro.algos.config import MPCConfig as TrainConfig
from repro.envs import make_env
from repro.protocol import STREAM_TEST


# --- the controller ----------------------------------------------------------------------------------------
def priority_order(state) -> np.ndarray:
    """CAV indices by the supervisor's priority p_m + p_d + p_h (DECISIONS.md §4, without the noise),
    highest first; ties by index."""
    from repro.safety.supervisor import priority_terms

    prio = [sum(priority_terms(state.f, state.k, state.n, i)) for i in range(state.n_cav)]
    return np.array(sorted(range(state.n_cav), key=lambda i: (-prio[i], i)), np.int64)


def shift_plan(plan: np.ndarray) -> np.ndarray:
    """The previous plan moved one interval on (its last command repeated): the warm start."""
    return np.concatenate([plan[:, 1:], plan[:, -1:]], axis=1)


class MPCController:
    """The per-step decision: commands (n_cav, 2) = [acceleration, steering] for a ``TrafficState``.

    ``reset(n_cav, rng)`` at each episode start; ``decide(state, ramp)`` with ``ramp[i]`` True for a CAV
    still on the ramp (its nominal path merges).  Solvers are built once per slot count and reused.
    """

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self._solvers: dict[int, tuple] = {}
        self.plan = np.zeros((0, 2, cfg.horizon))
        self.rng = np.random.default_rng(0)
        self.last_status: list[str] = []

    def solver(self, slots: int):
        if slots not in self._solvers:
            from repro.algos.mpc_model import build_solver

            self._solvers[slots] = build_solver(self.cfg, slots)
        return self._solvers[slots]

    def warm_up(self, slots: int) -> None:
        """Build the solver and compile the prediction now, so no decision time includes them."""
        from repro.algos import mpc_model as mm
        from repro.sim import dynamics as dyn

        self.solver(slots)
        f, k, z = np.zeros((dyn.NF, slots)), np.zeros((dyn.NK, slots), np.int64), np.zeros((0, self.cfg.horizon))
        mm.predict_others(f, k, 0, 0, z, z.copy(), np.ones((2, slots)), z.copy(), z.copy(), z.copy())

    def reset(self, n_cav: int, rng: np.random.Generator) -> None:
        self.plan = np.zeros((n_cav, 2, self.cfg.horizon))  # [cav, (acc, steer), interval]
        self.prev_command = np.zeros((n_cav, 2))
        self.rng = rng

    def prediction_gain(self, state) -> np.ndarray:
        gain = np.ones((2, state.f.shape[1]))
        a = self.cfg.prediction_noise
        if a > 0 and state.n > state.n_cav:
            gain[:, state.n_cav:state.n] = self.rng.uniform(1 - a, 1 + a, (state.n - state.n_cav, 2)).T
        return gain

    def decide(self, state, ramp) -> np.ndarray:
        from repro.algos import mpc_model as mm
        from repro.sim import dynamics as dyn
        from repro.sim import road

        cfg, n, nc, n_h = self.cfg, state.n, state.n_cav, self.cfg.horizon
        slots = state.f.shape[1]  # every other vehicle (at most n_max - 1) and the obstacle
        solver, lbw, ubw = self.solver(slots)
        gain = self.prediction_gain(state)
        plan = shift_plan(self.plan)
        px, py, pv = np.empty((n, n_h)), np.empty((n, n_h)), np.empty((n, n_h))
        self.last_status = [""] * nc
        for i in priority_order(state):
            mm.predict_others(state.f, state.k, n, nc, np.ascontiguousarray(plan[:, 0]),
                              np.ascontiguousarray(plan[:, 1]), gain, px, py, pv)
            others = [j for j in range(n) if j != i]
            ox, oy, ov = np.full((slots, n_h), mm.FAR), np.zeros((slots, n_h)), np.zeros((slots, n_h))
            ox[:len(others)], oy[:len(others)], ov[:len(others)] = px[others], py[others], pv[others]
            ox[len(others)], oy[len(others)] = road.OBSTACLE_X, road.OBSTACLE_Y  # the obstacle, standing
            f = state.f
            p = mm.pack_parameters([f[dyn.X, i], f[dyn.Y, i], f[dyn.H, i], f[dyn.V, i]], self.prev_command[i],
                                   bool(ramp[i]), cfg.v_des, ox, oy, ov)
            w0 = np.clip(plan[i].T.ravel(), lbw, ubw)
            sol = solver(x0=w0, p=p, lbx=lbw, ubx=ubw, lbg=0.0, ubg=np.inf)
            w = np.asarray(sol["x"]).ravel()
            self.last_status[i] = solver.stats()["return_status"]
            if not np.all(np.isfinite(w)):  # no usable iterate: brake straight (never seen in tests)
                w = np.tile([cfg.acc_min, 0.0], n_h)
            plan[i] = w.reshape(n_h, 2).T
        self.plan = plan
        self.prev_command = plan[:, :, 0].copy()
        return self.prev_command.copy()


# --- episodes through evaluate.run_episode -------------------------------------------------------------------------
class HoldPolicy:
    """run_episode's policy: a placeholder meta-action (the MPC env ignores it)."""

    def act(self, obs, mask, uniforms):
        return np.ones(len(obs), np.int64)  # IDLE


class MPCEpisodeEnv:
    """The env run_episode plays: ``step`` ignores the meta-actions and drives every CAV by the MPC through
    ``step_commands``; ``supervisor_ms`` = the decision time (ms) of the step, no interventions.
    ``reset(seed)`` also reseeds the controller's prediction noise from SeedSequence([run seed, seed])."""

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.env = make_env(cfg.task)  # the run's env (the config checks backend "fast", no tn)
        self.controller = MPCController(cfg)
        self.controller.warm_up(self.env.traffic_state().f.shape[1])
        self._ramp = np.zeros(0, bool)

    def reset(self, seed=None, n_cav=None, scene=None):
        obs, info = self.env.reset(seed=seed, n_cav=n_cav, scene=scene)
        entropy = [self.cfg.seed, STREAM_TEST] + ([] if seed is None else [int(seed)])
        self.controller.reset(self.env.n_cav, np.random.default_rng(np.random.SeedSequence(entropy)))
        self._ramp = np.asarray(info["ramp_cav"], bool) & ~np.asarray(info["on_main_road"], bool)
        return obs, info

    def step(self, actions=None):
        t0 = time.perf_counter()
        commands = self.controller.decide(self.env.traffic_state(), self._ramp)
        ms = (time.perf_counter() - t0) * 1e3
        obs, reward, terminated, truncated, info = self.env.step_commands(commands)
        self._ramp = self._ramp & ~np.asarray(info["on_main_road"], bool)
        info["interventions"] = np.zeros(self.env.n_cav, bool)
        self.supervisor_ms = ms  # a wall time: an attribute, as the merge env's supervisor time
        return obs, reward, terminated, truncated, info

    def close(self):
        self.env.close()


# --- the run directory --------------------------------------------------------------------------------------
def train(cfg: TrainConfig, run_dir, progress: bool = True, stop_after: int | None = None) -> Path:
    """Nothing to train: write the run's manifest as complete (``eval_only``), so ``runs.is_trained`` holds.
    ``progress`` and ``stop_after`` are accepted for the algorithm API and unused."""
    run_dir = Path(run_dir)
    runs.read_own_manifest(run_dir, cfg)
    if runs.is_trained(run_dir):
        return run_dir
    manifest = runs.new_manifest(cfg)
    manifest.update(status=runs.RunStatus.COMPLETE, eval_only=True, finished=runs.utc_now())
    runs.atomic_write_json(run_dir / runs.MANIFEST, manifest)
    return run_dir


def play(cfg: TrainConfig, episodes, progress: bool = False, description: str = "mpc") -> list[dict]:
    """Metrics rows (``evaluate.evaluate_policy``) of the MPC on ``episodes`` = [(seed, n_cav or None)]: its
    test entry point (repro.algorithms), played by the suite's episode loop on :class:`MPCEpisodeEnv`."""
    from repro.algos import evaluate  # the episode loop samples its uniforms with torch

    env = MPCEpisodeEnv(cfg)
    generator = evaluate.policy_generator(cfg.seed, STREAM_TEST)  # drawn by run_episode, unused
    with evaluate._progress(progress, description, len(episodes)) as advance:
        rows = evaluate.evaluate_policy(env, HoldPolicy(), generator, episodes, on_episode=lambda row: advance())
    env.close()
    return rows
