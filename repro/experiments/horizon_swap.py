"""Test a trained policy under another supervisor setting than it was trained with.

Table II couples two things: the policy a horizon T_n trains, and the protection that horizon gives at
test time. Swapping them apart (e.g. the T_n = 3 policy tested with T_n = 8, or the T_n = 8 policy with no
supervisor) tells which of the two a cell's collisions come from. The protocol is the final test's
(repro.algos.evaluate.test_run): seeds 0, 20, ..., 580, random CAV counts, actions sampled from the
run's test stream; only the supervisor horizon differs. Nothing is written to the run directory.
"""

from __future__ import annotations

from pathlib import Path

from repro.algos import runs
from repro.algos.config import from_manifest


def evaluate_with_horizon(run_dir: Path | str, tn: int | None, supervisor_mode: str | None = None) -> dict:
    """Summary (as in test.json) of the run's policy tested with supervisor horizon ``tn`` (None = off) and
    ``supervisor_mode`` ("paper" | "legacy"; None = the run's own, "paper" for a run trained without one)."""
    from repro.algos.evaluate import (
        STREAM_TEST,
        TEST_SEEDS,
        algo_module,
        evaluate_policy,
        policy_generator,
        summarize_test,
    )
    from repro.algos.ma2c import make_train_env

    run_dir = Path(run_dir)
    if not runs.is_trained(run_dir):
        raise ValueError(f"{run_dir}: not a trained run (needs a finished manifest.json and model.pt)")
    config = runs.read_manifest(run_dir)["config"]
    mod = algo_module(config["algo"])
    if not hasattr(mod, "load_policy"):
        raise ValueError(f"{run_dir}: {config['algo']} has no learned policy to test")
    cfg = from_manifest(mod.TrainConfig, config)
    policy = mod.load_policy(run_dir / runs.MODEL)
    # the run's own env (lanes, w_l, reward, ...) with only the supervisor horizon swapped
    mode = supervisor_mode or getattr(cfg, "supervisor_mode", "paper")
    env = make_train_env(_with_tn(cfg, tn, mode))
    rows = evaluate_policy(env, policy, policy_generator(cfg.seed, STREAM_TEST), [(s, None) for s in TEST_SEEDS])
    env.close()
    return {"run_id": run_dir.name, "trained_tn": cfg.tn, "tested_tn": tn,
            "tested_supervisor_mode": mode if tn is not None else None, **summarize_test(rows)}


def _with_tn(cfg, tn: int | None, supervisor_mode: str):
    """A copy of ``cfg`` with supervisor horizon ``tn`` and mode, without re-validating it (a benchmark's config
    does not accept a supervisor for training, but its policy may be tested under one)."""
    import copy

    out = copy.copy(cfg)
    out.tn = tn
    out.supervisor_mode = supervisor_mode
    return out
