"""Training throughput: episodes/s of a short run of an algorithm per (mode, T_n), projected to a full run.

Each cell trains a fresh run of ``episodes`` episodes (with the real evaluation schedule and checkpoints)
in a temporary directory on one core and reads the training wall time from its manifest.  Early
episodes end sooner (an untrained policy crashes), so the projection is optimistic by the ratio of the
mean episode length to 100 steps; ``projected_full_run_min_100`` assumes every episode lasts 100 steps.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

FULL_RUN_EPISODES = 20_000


def bench_train(modes, tns, episodes: int = 500, seed: int = 0, backend: str = "fast",
                algo: str = "ma2c") -> list[dict]:
    """One row per (mode, tn): episodes_per_s, steps_per_s, projected_full_run_min (20,000 episodes).
    ``algo``: ma2c or a benchmark (maa2c, mappo, maacktr: ``tns`` must be [None])."""
    from repro.algos import runs
    from repro.algos.config import config_class
    from repro.algos.evaluate import algo_module
    from repro.algos.ma2c import make_train_env

    cls, train = config_class(algo), algo_module(algo).train
    out = []
    for mode in modes:
        for tn in tns:
            cfg = cls(mode=mode, tn=tn, seed=seed, episodes=episodes, backend=backend)
            _warm_up(make_train_env(cfg))  # compile outside the timed loop
            with tempfile.TemporaryDirectory(prefix="repro-bench-") as tmp:
                run_dir = train(cfg, Path(tmp) / runs.run_id(cfg), progress=False)
                m = runs.read_manifest(run_dir)
            wall = m["wall_time_s"]
            steps = m["steps_per_s"] * wall
            eps = episodes / wall
            out.append({
                "algo": algo, "mode": mode, "tn": tn, "episodes": episodes, "wall_time_s": wall,
                "episodes_per_s": round(eps, 2), "steps_per_s": m["steps_per_s"],
                "mean_episode_steps": round(steps / episodes, 1),
                "projected_full_run_min": round(FULL_RUN_EPISODES / eps / 60, 1),
                "projected_full_run_min_100": round(FULL_RUN_EPISODES * 100 / m["steps_per_s"] / 60, 1),
            })
    return out


def _warm_up(env) -> None:
    import numpy as np

    obs, _ = env.reset(seed=0)
    env.step(np.ones(obs.shape[0], np.int64))
    env.close()


def print_train(rows: list[dict], console) -> None:
    from rich.table import Table

    table = Table(title="Training throughput (one core)")
    for col in ("algo", "mode", "T_n", "episodes", "eps/s", "steps/s", "steps/ep", "20k (min)", "20k x 100 (min)"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(r.get("algo", "ma2c"), r["mode"], "-" if r["tn"] is None else str(r["tn"]), str(r["episodes"]),
                      f"{r['episodes_per_s']:.1f}", f"{r['steps_per_s']:,.0f}",
                      f"{r['mean_episode_steps']:.0f}",
                      f"{r['projected_full_run_min']:.1f}", f"{r['projected_full_run_min_100']:.1f}")
    console.print(table)
