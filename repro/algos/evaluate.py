"""Running a policy for whole episodes: the one episode loop behind training, evaluation and the test.

- :func:`run_episode` plays one episode (optionally recording the transitions for an update) and
  returns its metrics, defined once for every use (DECISIONS.md §2):
  return = sum over steps of the mean CAV reward (``info["global_reward"]``), avg_speed = mean over steps
  of the mean CAV speed, crashed = any CAV crashed, steps, merged = every ramp CAV on the main road at
  the end, interventions = supervisor replacements summed over steps, supervisor_ms = mean per step.
- :func:`evaluate_policy` plays a list of (seed, n_cav) episodes: the in-training evaluation
  (:func:`eval_schedule`) and the final test (:data:`TEST_SEEDS`, random CAV counts).
- :func:`test_run` is the final test of a trained run directory; it writes ``test.csv`` and ``test.json``.

Actions are always sampled (never argmax) from uniforms drawn from a ``torch.Generator``: one block of
``(POLICY_STEPS, n_cav)`` uniforms per episode, so an episode consumes a fixed amount of the stream.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from repro import algorithms, runs
from repro.algos.config import from_manifest
from repro.envs import make_env
from repro.protocol import (  # noqa: F401 - the protocol's facts, read here by their users
    EVAL_SEEDS,
    POWER_EPISODES_EVAL_ONLY,
    POWER_SEEDS,
    STREAM_EVAL,
    STREAM_INIT,
    STREAM_POWER,
    STREAM_TEST,
    STREAM_TRAIN,
    TEST_SEEDS,
    eval_schedule,
    power_seeds,
    summarize_test,
    write_test,
)
from repro.scenario import N_ACTIONS, POLICY_STEPS, SCENE_FEATURES, obs_shape

OBS_SHAPE = obs_shape(1)


def policy_generator(*entropy: int) -> torch.Generator:
    """A ``torch.Generator`` seeded from ``SeedSequence(entropy)`` (e.g. run seed, stream, episode)."""
    state = np.random.SeedSequence([int(e) for e in entropy]).generate_state(1, np.uint64)[0]
    return torch.Generator().manual_seed(int(state))


def make_train_env(cfg):
    """The env of a run's config, ``repro.envs.make_env(cfg.task)`` (the name the notebooks use)."""
    return make_env(cfg.task)


class EpisodeBuffer:
    """One episode's transitions of all agents: observation, mask, executed action, training reward; with
    ``scene_rows`` also the scene's global state before each step (``env.scene_state()``, for a centralised
    critic)."""

    def __init__(self, max_cav: int, steps: int = POLICY_STEPS, obs: tuple[int, int] = OBS_SHAPE,
                 scene_rows: int = 0):
        self.scenes = np.zeros((steps, scene_rows, SCENE_FEATURES), np.float32) if scene_rows else None
        self.obs = np.zeros((steps, max_cav, *obs), np.float32)
        self.mask = np.zeros((steps, max_cav, N_ACTIONS), bool)
        self.actions = np.zeros((steps, max_cav), np.int64)
        self.rewards = np.zeros((steps, max_cav), np.float64)
        self.steps = 0
        self.n_cav = 0


def run_episode(env, policy, generator: torch.Generator, seed, n_cav: int | None = None,
                buffer: EpisodeBuffer | None = None, stored_action: str = "executed") -> dict:
    """Play one episode with actions sampled by ``policy.act(obs, mask, uniforms)``; return its metrics.

    With a ``buffer``, the transitions are recorded for the update; the action stored is the one the env
    EXECUTED (``info["executed_actions"]``: the supervisor's safe action where it replaced the proposal),
    or with ``stored_action="proposed"`` the one the policy sampled (what the authors' code stores).
    A merge env is stepped with ``advance`` (no info dict per step), any other env with ``step``.
    """
    obs, info = env.reset(seed=seed, n_cav=n_cav)
    n = obs.shape[0]
    u = torch.rand((POLICY_STEPS, n), generator=generator, dtype=torch.float64).numpy()
    stepper = env if hasattr(env, "advance") else _Advance(env)
    mask = info["action_mask"]
    ret = speed = sup_ms = 0.0
    interventions = 0
    t = 0
    while True:
        actions = policy.act(obs, mask, u[t])
        if buffer is not None:
            buffer.obs[t, :n] = obs
            buffer.mask[t, :n] = mask
            if buffer.scenes is not None:
                buffer.scenes[t] = env.scene_state()
        r = stepper.advance(actions)
        obs, mask = r.obs, r.action_mask
        if buffer is not None:
            buffer.actions[t, :n] = r.executed if stored_action == "executed" else actions
            buffer.rewards[t, :n] = r.reward
        ret += r.global_reward
        speed += float(r.speeds.sum()) / n
        if r.interventions is not None:
            interventions += int(np.count_nonzero(r.interventions))
            sup_ms += float(r.supervisor_ms)
        t += 1
        if r.terminated or t >= POLICY_STEPS:
            break
    if buffer is not None:
        buffer.steps, buffer.n_cav = t, n
    crashed, on_main = stepper.cav_flags()
    ramp = np.asarray(stepper.ramp_cav, bool)
    return {
        "n_cav": int(n),
        "steps": int(t),
        "return": float(ret),
        "avg_speed": speed / t,
        "crashed": bool(np.any(crashed)),
        "merged": bool(np.all(np.asarray(on_main, bool)[ramp])),
        "interventions": interventions,
        "supervisor_ms": sup_ms / t,
    }


class _Advance:
    """``advance`` for an env with only the ``step`` API (e.g. the MPC's episode env): the step's outcome in
    the attributes ``run_episode`` reads, the last info kept for the end-of-episode flags."""

    def __init__(self, env):
        self.env, self.info = env, {}

    def advance(self, actions):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        self.obs, self.reward, self.action_mask, self.info = obs, reward, info["action_mask"], info
        self.global_reward, self.speeds, self.executed = info["global_reward"], info["speeds"], info["executed_actions"]
        self.interventions, self.supervisor_ms = info.get("interventions"), getattr(self.env, "supervisor_ms", 0.0)
        self.terminated = terminated or truncated
        return self

    def cav_flags(self):
        return self.info["crashed"], self.info["on_main_road"]

    @property
    def ramp_cav(self):
        return self.info["ramp_cav"]


def evaluate_policy(env, policy, generator: torch.Generator, episodes, on_episode=None) -> list[dict]:
    """Play ``episodes`` = [(seed, n_cav or None), ...] in order; one metrics row per episode (with seed)."""
    rows = []
    for seed, n_cav in episodes:
        row = {"seed": int(seed), **run_episode(env, policy, generator, int(seed), n_cav)}
        rows.append(row)
        if on_episode is not None:
            on_episode(row)
    return rows


def test_run(run_dir, progress: bool = True, force: bool = False) -> dict:
    """Final test of a trained run of any algorithm (the manifest's): 30 episodes (seeds 0, 20, ..., 580,
    random CAV counts) with the run's own supervisor setting, actions sampled from a generator seeded from
    the run seed.

    Writes ``test.csv`` and ``test.json`` and returns the summary; an already tested run returns its
    ``test.json`` unless ``force``.
    """
    run_dir = Path(run_dir)
    if not runs.is_trained(run_dir):
        raise ValueError(f"{run_dir}: not a trained run (needs a finished manifest.json and model.pt)")
    if runs.is_complete(run_dir) and not force:
        return runs.read_test_summary(run_dir)
    return write_test(run_dir, runs.read_manifest(run_dir), test_rows(run_dir, progress=progress))


def test_rows(run_dir, seeds=None, progress: bool = False) -> list[dict]:
    """The final test's episode rows of a trained run, written nowhere: all of them, or those of the test
    ``seeds`` (a learned policy's episodes share one generator stream, so its ``seeds`` must be the first
    ones of :data:`TEST_SEEDS`; an algorithm with its own episode driver, the MPC's, reseeds every episode
    and takes any of them)."""
    run_dir = Path(run_dir)
    algo, cfg = run_algorithm(run_dir)
    seeds = TEST_SEEDS if seeds is None else tuple(int(s) for s in seeds)
    episodes = [(s, None) for s in seeds]
    if algo.test:
        return algo.test_entry()(cfg, episodes, progress, f"test {run_dir.name}")
    if seeds != TEST_SEEDS[: len(seeds)]:
        raise ValueError(f"a learned policy's test episodes share one generator stream: seeds must be the first "
                         f"of {TEST_SEEDS[:3]}..., got {seeds[:3]}...")
    policy, env = _policy_and_env(run_dir, algo, cfg)
    generator = policy_generator(cfg.seed, STREAM_TEST)
    with _progress(progress, f"test {run_dir.name}", len(episodes)) as advance:
        rows = evaluate_policy(env, policy, generator, episodes, on_episode=lambda row: advance())
    env.close()
    return rows


def run_algorithm(run_dir: Path):
    """(the run's algorithm, its table row; the run's config) from the run's manifest."""
    config = runs.read_manifest(run_dir)["config"]
    algo = algorithms.get(config["algo"])
    return algo, from_manifest(algo.config_class(), config)


def _policy_and_env(run_dir: Path, algo, cfg):
    """The run's trained policy (its model checked first) and its environment."""
    runs.check_model(run_dir)
    return algo.policy_entry()(run_dir / runs.MODEL), make_env(cfg.task)


def power_rows(run_dir, seeds, progress: bool = False) -> list[dict]:
    """The power-set episode rows of a trained run for ``seeds`` (any of :data:`POWER_SEEDS`), written nowhere.

    Unlike the paper's test, every power episode draws its actions from its own generator
    (``policy_generator(run seed, STREAM_POWER, episode seed)``), so an episode is the same whichever
    episodes are played before it: the set resumes in chunks and a row re-derives alone."""
    run_dir = Path(run_dir)
    algo, cfg = run_algorithm(run_dir)
    episodes = [(int(s), None) for s in seeds]
    if algo.test:  # its own episode driver, reseeded every episode (the MPC)
        return algo.test_entry()(cfg, episodes, progress, f"power {run_dir.name}")
    policy, env = _policy_and_env(run_dir, algo, cfg)
    rows = []
    with _progress(progress, f"power {run_dir.name}", len(episodes)) as advance:
        for seed, n_cav in episodes:
            generator = policy_generator(cfg.seed, STREAM_POWER, seed)
            rows.append({"seed": seed, **run_episode(env, policy, generator, seed, n_cav)})
            advance()
    env.close()
    return rows


def power_test_run(run_dir, progress: bool = True, force: bool = False, chunk: int = 50) -> dict:
    """The high-power test of a trained run (DECISIONS.md §2): :func:`power_seeds` episodes with the run's own
    supervisor setting, written to ``test_power.csv`` (the paper's test.csv untouched).

    Resumable: finished chunks of ``chunk`` episodes are kept in ``test_power.partial.csv`` (atomically
    rewritten) and the set continues from there; ``test_power.csv`` appears, atomically, only when complete.
    Returns the set's summary (:func:`summarize_test`); a complete set is read back unless ``force``."""
    import pandas as pd

    run_dir = Path(run_dir)
    if not runs.is_trained(run_dir):
        raise ValueError(f"{run_dir}: not a trained run (needs a finished manifest.json and model.pt)")
    final, partial = run_dir / runs.POWER_CSV, run_dir / runs.POWER_PARTIAL_CSV
    manifest = runs.read_manifest(run_dir)
    seeds = power_seeds(manifest["config"]["algo"])
    if final.exists() and not force:
        return summarize_test(runs.read_power_rows(run_dir))
    rows = pd.read_csv(partial).to_dict("records") if partial.exists() and not force else []  # floats round-trip
    if [int(r["seed"]) for r in rows] != list(seeds[: len(rows)]):
        rows = []  # not a prefix of this set (another version's file): start over
    wall: list[dict] = []
    with _progress(progress, f"power {run_dir.name}", len(seeds)) as advance:
        for _ in rows:
            advance()
        for start in range(len(rows), len(seeds), chunk):
            new = power_rows(run_dir, seeds[start:start + chunk])
            wall += new
            rows += [{k: r[k] for k in runs.TEST_COLUMNS} for r in new]
            runs.atomic_write_csv(partial, {k: [r[k] for r in rows] for k in runs.TEST_COLUMNS}, runs.TEST_COLUMNS)
            for _ in new:
                advance()
    runs.atomic_write_csv(final, {k: [r[k] for r in rows] for k in runs.TEST_COLUMNS}, runs.TEST_COLUMNS)
    if wall:
        runs.update_timing(run_dir, test_power=runs.wall_clock_means(wall))
    partial.unlink(missing_ok=True)
    return summarize_test(rows)


class _progress:
    """A minimal rich progress bar (no-op when disabled); the context value advances it by one."""

    def __init__(self, enabled: bool, description: str, total: int):
        self.enabled, self.description, self.total = enabled, description, total

    def __enter__(self):
        if not self.enabled:
            return lambda: None
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                            TimeRemainingColumn())
        self.bar.__enter__()
        task = self.bar.add_task(self.description, total=self.total)
        return lambda: self.bar.advance(task)

    def __exit__(self, *exc):
        if self.enabled:
            self.bar.__exit__(*exc)
        return False
