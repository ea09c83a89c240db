"""Test a trained policy under another supervisor setting than it was trained with.

Table II couples two things: the policy a horizon T_n trains, and the protection that horizon gives at
test time. Swapping them apart (e.g. the T_n = 3 policy tested with T_n = 8, or the T_n = 8 policy with no
supervisor) tells which of the two a cell's collisions come from. The protocol is the final test's
(repro.algos.evaluate.test_run): seeds 0, 20, ..., 580, random CAV counts, actions sampled from the
run's test stream; only the supervisor horizon differs. Nothing is written to the run directory.
"""

from __future__ import annotations

from pathlib import Path

from repro import runs
from repro.protocol import STREAM_TEST, TEST_SEEDS, summarize_test


def evaluate_with_horizon(run_dir: Path | str, tn: int | None, supervisor_mode: str | None = None) -> dict:
    """Summary (as in test.json) of the run's policy tested with supervisor horizon ``tn`` (None = off) and
    ``supervisor_mode`` ("paper" | "legacy"; None = the run's own, "paper" for a run trained without one)."""
    from repro.algos.evaluate import evaluate_policy, policy_generator, run_algorithm
    from repro.envs import make_env

    run_dir = Path(run_dir)
    if not runs.is_trained(run_dir):
        raise ValueError(f"{run_dir}: not a trained run (needs a finished manifest.json and model.pt)")
    algo, cfg = run_algorithm(run_dir)
    if not algo.policy:
        raise ValueError(f"{run_dir}: {algo.name} has no learned policy to test")
    policy = algo.policy_entry()(run_dir / runs.MODEL)
    # the run's own task (lanes, w_l, reward, ...) with only the supervisor swapped (a benchmark trains without
    # one, but its policy may be tested under one)
    task = cfg.task.replace(tn=tn, supervisor_mode=supervisor_mode or cfg.task.supervisor_mode)
    env = make_env(task)
    rows = evaluate_policy(env, policy, policy_generator(cfg.seed, STREAM_TEST), [(s, None) for s in TEST_SEEDS])
    env.close()
    return {"run_id": run_dir.name, "trained_tn": cfg.tn, "tested_tn": tn,
            "tested_supervisor_mode": task.supervisor_mode if task.supervised else None, **summarize_test(rows)}


# --- the supervisor alone: Table II's unsupervised bs policies under every horizon --------------------------
SUPERVISOR_ALONE_CSV = "supervisor_alone.csv"  # in the data directory
SUPERVISOR_ALONE_COLUMNS = ("run_id", "mode", "seed", "supervisor_mode", "tested_tn", "episodes", "collision_rate",
                            "avg_speed", "interventions_mean")


def supervisor_alone(data_dir: Path | str, supervisor_modes=("paper", "legacy"), progress=None) -> Path:
    """Test each of Table II's bs runs (no supervisor in training; Hard with curriculum) under every Table II
    horizon and each supervisor mode, into ``<data_dir>/supervisor_alone.csv`` (one row per run x mode x
    horizon; rewritten atomically after every row, rows already there are kept, so an interrupted pass
    resumes).  ``progress(done, total)`` is called after each row."""
    import csv
    import io

    from repro.experiments import registry
    from repro.experiments.cache import Cache
    from repro.runs import RunStatus, atomic_write_text

    data_dir = Path(data_dir)
    cache = Cache(data_dir)
    bs_runs = [cache.find(s) for g in registry.get("table2").groups if g.label == "bs" for s in g.specs]
    missing = sum(rec is None or rec.status is not RunStatus.COMPLETE for rec in bs_runs)
    if missing:
        raise ValueError(f"supervisor_alone: Table II's bs runs are not all complete ({missing} missing)")
    path = data_dir / SUPERVISOR_ALONE_CSV
    rows = {}
    if path.is_file():
        for r in csv.DictReader(io.StringIO(path.read_text())):
            rows[(r["run_id"], r["supervisor_mode"], int(r["tested_tn"]))] = r
    todo = [(rec, m, tn) for m in supervisor_modes for tn in registry.T_N for rec in bs_runs]
    for k, (rec, m, tn) in enumerate(todo):
        key = (rec.path.name, m, tn)
        if key not in rows:
            s = evaluate_with_horizon(rec.path, tn, m)
            rows[key] = {"run_id": rec.path.name, "mode": rec.config["mode"], "seed": rec.config["seed"],
                         "supervisor_mode": m, "tested_tn": tn, "episodes": s["episodes"],
                         "collision_rate": repr(s["collision_rate"]["mean"]), "avg_speed": repr(s["avg_speed"]["mean"]),
                         "interventions_mean": repr(s["interventions_mean"])}
            buf = io.StringIO()
            w = csv.DictWriter(buf, fieldnames=SUPERVISOR_ALONE_COLUMNS, lineterminator="\n")
            w.writeheader()
            for key_ in sorted(rows, key=lambda t: (t[1], t[2], t[0])):
                w.writerow({c: rows[key_][c] for c in SUPERVISOR_ALONE_COLUMNS})
            atomic_write_text(path, buf.getvalue())
        if progress:
            progress(k + 1, len(todo))
    return path


if __name__ == "__main__":  # python -m repro.experiments.horizon_swap [DATA_DIR]: the pass of docs/reproduction.md
    import sys

    from repro.experiments.specs import default_data_dir

    out = supervisor_alone(sys.argv[1] if len(sys.argv) > 1 else default_data_dir("full"),
                           progress=lambda k, n: print(f"{k}/{n}", end="\r", flush=True))
    print(out)
