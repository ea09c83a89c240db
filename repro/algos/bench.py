"""Training throughput: episodes/s of a short run of an algorithm per (mode, T_n), projected to a full run.

Each cell trains a fresh run of ``episodes`` episodes (with the real evaluation schedule and checkpoints)
in a temporary directory on one core and reads the training wall time from its manifest; the process's
CPU time over the same training is kept too (``cpu_time_s``: unlike the wall time it does not count the
time the process waited for a core on a shared machine).  Early episodes end sooner (an untrained policy
crashes), so the projection is optimistic by the ratio of the mean episode length to 100 steps;
``projected_full_run_min_100`` assumes every episode lasts 100 steps.

Costs are compared as ratios within one call: a supervised row's ``ratio_vs_unsupervised`` is the
unsupervised episodes/s of the same mode in the same call divided by its own (None without an
unsupervised row), ``step_ratio_vs_unsupervised`` the same with steps/s (a supervised policy crashes less,
so its episodes are longer), ``cpu_ratio_vs_unsupervised`` the same with CPU time per episode, and
``ratio_without_supervisor`` the episodes ratio with the supervisor's own decision time (timing.json's
per-step means times the steps, training and its evaluations) taken out of the supervised run's wall time:
what a supervisor costing nothing would reach, given that its episodes are longer and its updates bigger.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from repro.algos.config import TrainConfig

FULL_RUN_EPISODES = 20_000


def bench_train(modes, tns, episodes: int = 500, seed: int = 0, backend: str = "fast",
                algo: str = TrainConfig.ALGO) -> list[dict]:
    """One row per (mode, tn): episodes_per_s, steps_per_s, projected_full_run_min (20,000 episodes) and
    the ratios to the unsupervised row of the same mode (see the module doc).
    ``algo``: ma2c or a benchmark (maa2c, mappo, maacktr: ``tns`` must be [None])."""
    from repro import algorithms, runs

    row = algorithms.get(algo)
    cls, train = row.config_class(), row.train_entry()
    out = []
    for mode in modes:
        for tn in tns:
            cfg = cls(mode=mode, tn=tn, seed=seed, episodes=episodes, backend=backend)
            with tempfile.TemporaryDirectory(prefix="repro-bench-") as tmp:
                # a 2-episode run first: numba loads, torch's first calls and imports stay out of the timing
                train(cls(mode=mode, tn=tn, seed=seed, episodes=2, backend=backend), Path(tmp) / "warm-up",
                      progress=False)
                cpu0 = time.process_time()
                run_dir = train(cfg, Path(tmp) / runs.run_id(cfg), progress=False)
                cpu = time.process_time() - cpu0
                m = runs.read_manifest(run_dir)
                timing = runs.read_timing(run_dir)
                evals = runs.RunRecord.read(run_dir).evals()
                eval_steps = int(evals["steps"].sum()) if len(evals) else 0
            wall = m["wall_time_s"]
            steps = m["steps_per_s"] * wall
            supervisor_s = _supervisor_seconds(timing, steps, eval_steps)
            eps = episodes / wall
            out.append({
                "algo": algo, "mode": mode, "tn": tn, "episodes": episodes, "wall_time_s": wall,
                "episodes_per_s": round(eps, 2), "steps_per_s": m["steps_per_s"],
                "mean_episode_steps": round(steps / episodes, 1),
                "projected_full_run_min": round(FULL_RUN_EPISODES / eps / 60, 1),
                "projected_full_run_min_100": round(FULL_RUN_EPISODES * 100 / m["steps_per_s"] / 60, 1),
                "cpu_time_s": round(cpu, 3),
                "supervisor_time_s": None if tn is None else round(supervisor_s, 3),
            })
    return add_ratios(out)


def _supervisor_seconds(timing: dict, train_steps: float, eval_steps: int) -> float:
    """The supervisor's decision time over a run: timing.json's mean ms per step of the training and of the
    evaluation episodes times their steps (a mean of per-episode means: a close estimate, not a sum)."""
    train = timing.get("train", {}).get("supervisor_ms_mean") or 0.0
    evals = timing.get("evals", {}).get("supervisor_ms_mean") or 0.0
    return (train * train_steps + evals * eval_steps) / 1e3


def add_ratios(rows: list[dict]) -> list[dict]:
    """Each row gets ``ratio_vs_unsupervised`` (episodes/s of the unsupervised row of its mode / its own),
    ``step_ratio_vs_unsupervised`` (steps/s) and ``cpu_ratio_vs_unsupervised`` (CPU time per episode, own /
    unsupervised), ``ratio_without_supervisor`` (the episodes ratio with the row's ``supervisor_time_s`` taken
    out of its wall time): None where the call has no unsupervised row for that mode (1.0 for that row
    itself)."""
    base = {(r["algo"], r["mode"]): r for r in rows if r["tn"] is None}
    for r in rows:
        b = base.get((r["algo"], r["mode"]))
        r["ratio_vs_unsupervised"] = None if b is None else round(b["episodes_per_s"] / r["episodes_per_s"], 3)
        r["step_ratio_vs_unsupervised"] = None if b is None else round(b["steps_per_s"] / r["steps_per_s"], 3)
        r["cpu_ratio_vs_unsupervised"] = None if b is None or "cpu_time_s" not in r else \
            round((r["cpu_time_s"] / r["episodes"]) / (b["cpu_time_s"] / b["episodes"]), 3)
        sup = r.get("supervisor_time_s") or 0.0
        r["ratio_without_supervisor"] = None if b is None else \
            round(((r["wall_time_s"] - sup) / r["episodes"]) / (b["wall_time_s"] / b["episodes"]), 3)
    return rows


def print_train(rows: list[dict], console) -> None:
    from rich.table import Table

    table = Table(title="Training throughput (one core)")
    for col in ("algo", "mode", "T_n", "episodes", "eps/s", "steps/s", "steps/ep", "20k (min)", "20k x 100 (min)",
                "x unsup. (eps)", "x unsup. (steps)", "x unsup. (CPU)", "x unsup. (free sup.)"):
        table.add_column(col, justify="right")

    def ratio(v):
        return "-" if v is None else f"{v:.2f}"

    for r in rows:
        table.add_row(r.get("algo", TrainConfig.ALGO), r["mode"], "-" if r["tn"] is None else str(r["tn"]),
                      str(r["episodes"]),
                      f"{r['episodes_per_s']:.1f}", f"{r['steps_per_s']:,.0f}",
                      f"{r['mean_episode_steps']:.0f}",
                      f"{r['projected_full_run_min']:.1f}", f"{r['projected_full_run_min_100']:.1f}",
                      ratio(r.get("ratio_vs_unsupervised")), ratio(r.get("step_ratio_vs_unsupervised")),
                      ratio(r.get("cpu_ratio_vs_unsupervised")), ratio(r.get("ratio_without_supervisor")))
    console.print(table)
