"""The controller, its (trivial) training and its test, on repro's public API only: ``repro.envs.make_env`` for
the run's env, ``repro.algos.evaluate`` for the episode loop and its metrics, ``repro.runs`` for the run
directory, ``repro.protocol`` for the episodes and streams of the paper's protocol."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from repro import runs
from repro.algos import evaluate
from repro.envs import make_env
from repro.protocol import STREAM_EVAL, STREAM_TEST, STREAM_TRAIN, eval_schedule
from repro.scenario import FASTER, IDLE, LANE_LEFT, LANE_RIGHT, SLOWER
from repro.sim import dynamics as dyn
from repro.sim.rules import SPEED_LEVELS
from repro_idm_mobil.config import IDMMOBILConfig


class IDMMOBIL:
    """``act(obs, mask, uniforms)`` of the episode loop, deciding from the state of ``env`` (the env the loop
    steps); the observation and the uniforms are not used (no randomness)."""

    def __init__(self, env, accel_threshold: float):
        self.env, self.accel_threshold = env, accel_threshold

    def act(self, obs: np.ndarray, mask: np.ndarray, u: np.ndarray) -> np.ndarray:
        state = self.env.traffic_state()
        f, k, n = state.f.copy(), state.k.copy(), state.n  # the rules may write scratch values: a copy
        return np.array([self._decide(f, k, n, i, mask[i]) for i in range(obs.shape[0])], np.int64)

    def _decide(self, f, k, n, i, allowed) -> int:
        if k[dyn.CRASHED, i]:
            return IDLE
        lane = k[dyn.LANE, i]
        if lane == k[dyn.TLANE, i]:  # not changing lanes already: MOBIL on the lanes a change leads to
            for action in (LANE_LEFT, LANE_RIGHT):
                if allowed[action]:
                    target = _lane_change_target(f, k, i, action)
                    if target != lane and dyn.mobil_accepts(f, k, n, i, target):
                        return action
        front, _ = dyn.neighbour_vehicles(f, n, i, lane)
        own = f[dyn.TSPEED, i]
        f[dyn.TSPEED, i] = SPEED_LEVELS[-1]  # IDM's desired speed: the top speed level
        acc = dyn.idm_acceleration(f, k, i, front)
        f[dyn.TSPEED, i] = own
        if acc > self.accel_threshold and allowed[FASTER]:
            return FASTER
        if acc < -self.accel_threshold and allowed[SLOWER]:
            return SLOWER
        return IDLE


def _lane_change_target(f, k, i, action: int) -> int:
    """The lane the meta-action ``action`` would make CAV ``i`` head for (the env's own rule, on a copy)."""
    f1, k1 = f[:, i:i + 1].copy(), k[:, i:i + 1].copy()
    dyn.apply_meta_action(f1, k1, 0, action)
    return int(k1[dyn.TLANE, 0])


def play(cfg: IDMMOBILConfig, episodes, progress: bool = False, description: str = "idm-mobil") -> list[dict]:
    """Metrics rows of the controller on ``episodes`` = [(seed, n_cav or None)] (the test entry point of the
    algorithm's row: the paper's test, the high-power set)."""
    env = make_env(cfg.task)
    controller = IDMMOBIL(env, cfg.accel_threshold)
    generator = evaluate.policy_generator(cfg.seed, STREAM_TEST)  # drawn by the loop, unused
    with evaluate._progress(progress, description, len(episodes)) as advance:
        rows = evaluate.evaluate_policy(env, controller, generator, episodes, on_episode=lambda row: advance())
    env.close()
    return rows


def train(cfg: IDMMOBILConfig, run_dir, progress: bool = True, stop_after: int | None = None) -> Path:
    """"Training" with nothing to learn: the controller plays the run's ``episodes`` training episodes (episode
    k: ``SeedSequence([seed, k])``, as a learner's) and its evaluations every ``eval_every``, so the run has
    the files of a trained run (train.csv.gz, evals.csv, model.pt with the controller's parameter) and its
    flat curve is drawn beside the learners'.  ``stop_after`` is accepted for the algorithm API and unused."""
    run_dir = Path(run_dir)
    runs.read_own_manifest(run_dir, cfg)
    if runs.is_trained(run_dir):
        return run_dir
    run_dir.mkdir(parents=True, exist_ok=True)
    manifest = runs.new_manifest(cfg)
    env, eval_env = make_env(cfg.task), make_env(cfg.task)
    controller, eval_controller = IDMMOBIL(env, cfg.accel_threshold), IDMMOBIL(eval_env, cfg.accel_threshold)
    generator = evaluate.policy_generator(cfg.seed, STREAM_TRAIN)
    schedule = eval_schedule(cfg.mode, cfg.eval_episodes, cfg.task.lanes)
    train_rows = {c: [] for c in runs.TRAIN_COLUMNS}
    eval_rows = {c: [] for c in runs.EVAL_COLUMNS}
    t0 = time.perf_counter()
    with evaluate._progress(progress, runs.run_name(cfg), cfg.episodes) as advance:
        for done in range(cfg.episodes):
            row = evaluate.run_episode(env, controller, generator, np.random.SeedSequence([cfg.seed, done]))
            row = {"episode": done, **row, "loss": None, "entropy": None}  # no update: empty cells
            for c in runs.TRAIN_COLUMNS:
                train_rows[c].append(row[c])
            if (done + 1) % cfg.eval_every == 0:
                ev = evaluate.evaluate_policy(eval_env, eval_controller,
                                              evaluate.policy_generator(cfg.seed, STREAM_EVAL, done + 1), schedule)
                for j, r in enumerate(ev):
                    r = {"train_episode": done + 1, "eval_index": j, **r}
                    for c in runs.EVAL_COLUMNS:
                        eval_rows[c].append(r[c])
            advance()
    wall = time.perf_counter() - t0
    env.close()
    eval_env.close()
    runs.atomic_write_csv(run_dir / runs.EVALS_CSV, eval_rows, runs.EVAL_COLUMNS)
    runs.atomic_write_csv(run_dir / runs.TRAIN_CSV, train_rows, runs.TRAIN_COLUMNS, runs.TRAIN_FLOAT_FORMAT)
    runs.atomic_torch_save(run_dir / runs.MODEL, {"accel_threshold": cfg.accel_threshold})
    steps = sum(train_rows["steps"])
    manifest.update(status=runs.RunStatus.COMPLETE, episodes_done=cfg.episodes, finished=runs.utc_now(),
                    wall_time_s=round(wall, 3), steps_per_s=round(steps / wall, 1) if wall > 0 else None)
    runs.atomic_write_json(run_dir / runs.MANIFEST, manifest)
    return run_dir
