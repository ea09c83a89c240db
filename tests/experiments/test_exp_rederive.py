"""Proof that the committed cache came from this code (heavy: ``pytest -m slow``): re-train a cached run's first
400 episodes from its manifest and reproduce its first two evaluation points (within 1e-6), for MA2C (from
scratch, curriculum, with the supervisor, two through lanes) and MAA2C; re-play the MPC's whole test.
Bit-identical training holds on the machine type that trained the run: a run whose first 10 episodes show
another CPU's float32 rounding and whose 400 episodes then part skips, saying so (conftest.other_numerics);
the runs here come from several machines.
(The default suite re-derives 10 training episodes and re-tests a model of every algorithm:
test_exp_retest.py.)"""

from __future__ import annotations

import pandas as pd
import pytest

METRICS = ["return", "avg_speed", "crashed", "steps", "merged", "n_cav"]
PREFIX = {
    "scratch": "ma2c-hard-local-wc200-s0-afe4d68f",
    "curriculum": "ma2c-hard-local-wc200-s0-cur-95ab96df",
    # executed-action runs of tableS1 (they stay, as its supplement, while the supervised studies move on)
    "supervised": "ma2c-medium-local-wc200-tn8-s0-b9614887",
    "two-lanes": "ma2c-medium-local-wc200-lanes2-s0-45e65cab",
    "maa2c": "maa2c-medium-global-wc200-s2021-182a076f",
    # trained in the 2026-12 sessions (the legacy supervisor: tableS2)
    "legacy-supervisor": "ma2c-medium-local-wc200-tn3-legacy-store-proposed-s0-d2e34bc7",
    "legacy-supervisor-2": "ma2c-medium-local-wc200-tn10-legacy-store-proposed-s0-3122cf49",
}


@pytest.mark.slow
@pytest.mark.parametrize("pick", list(PREFIX))
def test_cached_run_rederives(pick, tmp_path, committed_run, committed_config, other_numerics):
    from repro import algorithms

    run = committed_run(PREFIX[pick])
    cfg = committed_config(run, episodes=400)
    out = algorithms.get(cfg.algo).train_entry()(cfg, tmp_path / run.name, progress=False)

    cached = pd.read_csv(run / "evals.csv")
    fresh = pd.read_csv(out / "evals.csv")
    cached = cached[cached.train_episode <= 400].reset_index(drop=True)
    assert list(fresh.train_episode.unique()) == [200, 400]
    assert len(fresh) == len(cached) > 0
    diffs = {col: (fresh[col].astype(float) - cached[col].astype(float)).abs().max() for col in METRICS}
    if any(d > 1e-6 for d in diffs.values()) and (why := other_numerics(run)):
        pytest.skip(why)
    for col, diff in diffs.items():
        assert diff <= 1e-6, f"{run.name}: {col} differs by {diff}"


@pytest.mark.slow
def test_the_mpcs_whole_test_replays(committed_run):
    from repro.experiments import retest

    result = retest.retest(committed_run("mpc-medium-global-wc200-s0-3a2bbec9"))
    assert result.episodes == 30 and result.equal, str(result)
