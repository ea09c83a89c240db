"""Record one test episode of a trained run, vehicle by vehicle, for the policy figure (Fig. 15).

The episode is the run's first test episode (seed 0, random CAV count) replayed with the same
generator stream as ``repro.algos.evaluate.test_run``, so it is the episode test.csv's first row scores.
"""

from __future__ import annotations

from pathlib import Path

from repro import runs

COLUMNS = runs.POLICY_EPISODE_COLUMNS


def record_policy_episode(run_dir: Path | str, seed: int = 0, n_cav: int | None = None) -> Path:
    import numpy as np
    import torch

    from repro.algos import evaluate
    from repro.envs import make_env

    run_dir = Path(run_dir)
    algo, cfg = evaluate.run_algorithm(run_dir)
    policy = algo.policy_entry()(run_dir / runs.MODEL)
    env = make_env(cfg.task)
    generator = evaluate.policy_generator(cfg.seed, evaluate.STREAM_TEST)
    obs, info = env.reset(seed=seed, n_cav=n_cav)
    n = obs.shape[0]
    u = torch.rand((evaluate.POLICY_STEPS, n), generator=generator, dtype=torch.float64).numpy()
    cols = {c: [] for c in COLUMNS}

    def record(step, actions):
        x, y, _, v, lane, crashed, is_cav, _ = env.arrays()
        for i in range(env.n):
            act = int(actions[i]) if actions is not None and i < n else -1  # -1: HDV or initial state
            row = (step, i, int(is_cav[i]), float(x[i]), float(y[i]), float(v[i]), int(lane[i]),
                   int(crashed[i]), act)
            for c, val in zip(COLUMNS, row, strict=True):
                cols[c].append(val)

    record(0, None)
    for t in range(evaluate.POLICY_STEPS):
        actions = policy.act(obs, info["action_mask"], u[t])
        obs, _, terminated, truncated, info = env.step(actions)
        record(t + 1, np.asarray(info["executed_actions"]))
        if terminated or truncated:
            break
    env.close()
    return runs.atomic_write_csv(run_dir / runs.POLICY_EPISODE, cols, COLUMNS)
