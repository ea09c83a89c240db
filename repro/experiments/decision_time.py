"""Table II's decision time, measured in a dedicated pass instead of during the test.

The supervisor's wall time per call depends on what else the machine does (identical computations in the
cache differ 5x between runs), so it is not read from the runs' test episodes. This pass replays the first
cached test episodes of a supervised run (same seeds, same policy stream: the same decisions, checked against
test.csv), times every ``env.step`` and reads the supervisor's own time from ``env.supervisor_ms``. The
first episode is a warm-up. Reported per run, in the run's ``timing.json`` (section ``decision_time``):

- ``supervisor_ms_median``: median wall time of one supervisor call (all CAVs of a policy step);
- ``sim_step_ms_median``: median wall time of the rest of that ``env.step`` (the simulator: 3 sub-steps,
  rewards, observations), measured in the same calls;
- ``ratio``: the first over the second -- the machine-robust number (how many simulator steps one
  decision costs).
"""

from __future__ import annotations

import time
from pathlib import Path

from repro import runs
from repro.protocol import STREAM_TEST, TEST_SEEDS

EPISODES = 6  # replayed test episodes per run, the first a warm-up: 500 timed calls
COMPARED = ("n_cav", "return", "avg_speed", "crashed", "steps", "merged", "interventions")


class TimedEnv:
    """Wraps an env: records (step wall time ms, supervisor ms) of every ``step``."""

    def __init__(self, env):
        self.env = env
        self.samples: list[tuple[float, float]] = []

    def reset(self, **kw):
        return self.env.reset(**kw)

    def step(self, actions):
        t0 = time.perf_counter()
        out = self.env.step(actions)
        ms = (time.perf_counter() - t0) * 1e3
        self.samples.append((ms, float(self.env.supervisor_ms)))
        return out

    def close(self):
        self.env.close()


def measure_run(run_dir: Path | str, episodes: int = EPISODES) -> dict:
    """Replay ``episodes`` cached test episodes of a supervised run and time them (see the module doc)."""
    import numpy as np

    from repro.algos.evaluate import policy_generator, run_algorithm, run_episode
    from repro.envs import make_env

    run_dir = Path(run_dir)
    if episodes < 2:
        raise ValueError(f"episodes must be >= 2 (one warm-up), got {episodes}")
    if not runs.is_complete(run_dir):
        raise ValueError(f"{run_dir}: not a complete run (trained and tested)")
    algo, cfg = run_algorithm(run_dir)
    if not cfg.task.supervised:
        raise ValueError(f"{run_dir}: no supervisor (tn is None), no decision time to measure")
    policy = algo.policy_entry()(run_dir / runs.MODEL)
    env = TimedEnv(make_env(cfg.task))
    generator = policy_generator(cfg.seed, STREAM_TEST)
    cached = runs.read_run_csv(run_dir, runs.TEST_CSV)  # pandas >= 3 parses floats round-trip
    timed_from = 0
    for i, seed in enumerate(TEST_SEEDS[:episodes]):
        if i == 1:
            timed_from = len(env.samples)  # episode 0 warms up (numba, caches)
        row = run_episode(env, policy, generator, seed)
        want = cached.iloc[i]
        diff = [k for k in COMPARED if not _same(row[k], want[k])]
        if diff:
            raise ValueError(f"{run_dir.name}: replayed test episode {i} (seed {seed}) differs from test.csv in "
                             f"{', '.join(diff)}; re-test the run with the current code first")
    env.close()
    step_ms, sup_ms = np.array(env.samples[timed_from:]).T
    sup_median = float(np.median(sup_ms))
    sim_median = float(np.median(step_ms - sup_ms))
    return {"supervisor_ms_median": sup_median, "sim_step_ms_median": sim_median,
            "ratio": sup_median / sim_median, "calls": int(sup_ms.size), "episodes": episodes - 1,
            "measured": runs.utc_now()}


def _same(a, b) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return bool(a) == bool(b)
    return float(a) == float(b)


def measure(run_dirs, episodes: int = EPISODES, force: bool = False, progress: bool = True) -> list[dict]:
    """Measure every run in ``run_dirs`` (skipping those already measured unless ``force``) and record each
    result in its timing.json; returns ``[{"run_id", **result}]`` of the runs measured now."""
    from repro.algos.evaluate import _progress

    run_dirs = [Path(d) for d in run_dirs]
    todo = [d for d in run_dirs if force or "decision_time" not in runs.read_timing(d)]
    out = []
    with _progress(progress, "decision time", len(todo)) as advance:
        for d in todo:
            result = measure_run(d, episodes)
            runs.update_timing(d, decision_time=result)
            out.append({"run_id": d.name, **result})
            advance()
    return out


def artifact_runs(artifact_id: str, data_dir: Path | str) -> list[Path]:
    """Run directories of the artifact's complete supervised runs in the cache."""
    from repro.experiments import registry
    from repro.experiments.cache import Cache

    cache = Cache(data_dir)
    dirs = []
    for spec in registry.get(artifact_id).specs():
        rec = cache.complete(spec) if spec.config.tn is not None else None
        if rec is not None:
            dirs.append(rec.path)
    return dirs
