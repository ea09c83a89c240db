"""Regression checks that re-execute: cached models re-tested, cached training prefixes re-derived, with the
current code, on a fixed stratified set of cached runs (every algorithm; with and without the supervisor; one
and two through lanes; the MPC).  A change of the simulator, the reward, the supervisor or an algorithm moves
their numbers and fails here; ``repro check --rerun`` re-tests the whole cache.

The runs are fixed by id: a committed run that goes missing is a failure, not a skip.
"""

from __future__ import annotations

import io
import json

import pandas as pd
import pytest

from repro import algorithms, runs
from repro.algos import evaluate
from repro.experiments import retest

# One run per stratum.  Supervised MA2C: an executed-action run of tableS1 (kept as its supplement while the
# supervised studies are retrained with the proposed action).
STRATIFIED = {
    "ma2c": "ma2c-medium-local-wc200-s2000-42d62c9d",
    "ma2c-supervised": "ma2c-hard-local-wc200-tn8-s0-cur-87c8af5d",
    "ma2c-two-lanes": "ma2c-easy-local-wc200-lanes2-s2021-80ed0956",
    "maa2c": "maa2c-easy-global-wc200-s0-b9f0149e",
    "mappo": "mappo-medium-global-wc200-s2000-dafa03b1",
    "maacktr": "maacktr-hard-global-wc200-s2021-1b405180",
    "mpc": "mpc-easy-global-wc200-s2000-b1408155",
}
# The MPC solves an NLP per CAV and step (~10 s per Easy episode): one episode (seed 40, 2 CAVs) here; its
# episodes reseed the controller each, so any of them replays alone.  Every episode: repro check --rerun.
MPC_SEEDS = (40,)
PREFIX_EPISODES = 10  # training episodes re-derived per run (the whole 400-episode prefix: test_exp_rederive)
# The headline runs: a regression only the supervised or the benchmark code paths show moves their numbers.
# Their first test episodes (a learned policy's test episodes share one generator stream: a prefix replays).
HEADLINE = {
    "table2-tn8": "ma2c-hard-local-wc200-tn8-store-proposed-s0-cur-24a9c775",  # Table II, bs + T_n = 8
    "fig16-two-lanes-tn8": "ma2c-easy-local-wc200-tn8-lanes2-store-proposed-s0-d256c52c",  # §V-G, supervised
    "table3-mappo-standard": "mappo-hard-global-wc200-standard-s0-b2e7ef5b",
    "table3-maacktr-standard": "maacktr-hard-global-wc200-standard-s0-fe7d4f5d",
}
HEADLINE_EPISODES = 3


@pytest.mark.parametrize("key", list(STRATIFIED))
def test_cached_model_retests_equal(key, committed_run):
    run = committed_run(STRATIFIED[key])
    result = retest.retest(run, MPC_SEEDS if key == "mpc" else None)
    assert result.episodes == (len(MPC_SEEDS) if key == "mpc" else len(evaluate.TEST_SEEDS))
    assert result.equal, str(result)


@pytest.mark.parametrize("key", list(HEADLINE))
def test_headline_run_retests_its_first_episodes_exactly(key, committed_run):
    run = committed_run(HEADLINE[key])
    result = retest.retest(run, evaluate.TEST_SEEDS[:HEADLINE_EPISODES])
    assert result.episodes == HEADLINE_EPISODES and result.equal, str(result)


def test_check_rerun_retests_only_the_runs_named(capsys, tmp_path, committed_run):
    """`repro check --rerun RUN` re-tests that run only (the others' cached tests judged as they are)."""
    from repro.cli import main

    data = tmp_path / "data"
    (data / "runs").mkdir(parents=True)
    for key in ("ma2c", "maa2c"):
        (data / "runs" / STRATIFIED[key]).symlink_to(committed_run(STRATIFIED[key]))
    (data / "tolerances.toml").write_text("")
    code = main(["check", "--rerun", "--data-dir", str(data), STRATIFIED["ma2c"]])
    out = capsys.readouterr().out
    assert code == 0 and "re-tested 1 runs with the current code: 1 equal to the cache, 0 differ" in out, out


@pytest.mark.parametrize("key", [k for k in STRATIFIED if k != "mpc"])
def test_cached_training_prefix_rederives(key, tmp_path, committed_run, committed_config):
    """The first training episodes of a cached run, re-trained from its manifest, give the same log rows as
    written (8 significant digits: return, speed, steps, crashes, interventions), timings aside and the
    learner's float32 statistics (loss, entropy) within 1e-6 + 1e-5 relative (retest.LEARNER_COLUMNS: their
    last digits follow the CPU's vector width)."""
    run = committed_run(STRATIFIED[key])
    cfg = committed_config(run, episodes=PREFIX_EPISODES)
    out = algorithms.get(cfg.algo).train_entry()(cfg, tmp_path / run.name, progress=False)
    fresh = runs.read_csv_text(out / runs.TRAIN_CSV)
    assert len(pd.read_csv(io.StringIO(fresh))) == PREFIX_EPISODES
    assert retest.training_log_differences(runs.read_csv_text(run / runs.TRAIN_CSV), fresh) == [], run.name


def test_training_log_differences_tolerate_only_the_learner_statistics():
    cached = "episode,return,loss,entropy,supervisor_ms\n0,1.5,18.981419,1.6054822,0.1\n1,2.5,0.96675205,1.6,0.2\n"
    last_bits = "episode,return,loss,entropy,supervisor_ms\n0,1.5,18.981421,1.6054821,9.9\n"
    assert retest.training_log_differences(cached, last_bits) == []  # a prefix; loss off by 1e-7 relative
    assert retest.training_log_differences(cached, cached.replace("18.981419", "18.99")) == \
        ["episode 0 loss: 18.99 != cached 18.981419"]
    small = "episode,return,loss,entropy\n5,1.5,0.021654367,1.6\n"  # K-FAC's small loss: the absolute floor
    assert retest.training_log_differences(small, small.replace("0.021654367", "0.021654928")) == []
    assert retest.training_log_differences(small, small.replace("0.021654367", "0.021657")) != []
    assert retest.training_log_differences(cached, cached.replace("1.5,", "1.5000001,")) == \
        ["episode 0 return: 1.5000001 != cached 1.5"]  # the episode itself: exactly as written
    assert retest.training_log_differences(cached, cached + "2,1,1,1,1\n")[0].startswith("3 episodes")
    assert retest.training_log_differences(cached, "episode,return\n0,1.5\n")[0].startswith("columns")


def test_differences_name_the_cell_and_ignore_timings():
    cached_csv = "seed,n_cav,return,supervisor_ms\n0,2,1.5,0.1\n20,3,2.5,0.2\n"
    assert retest.differences(cached_csv, "seed,n_cav,return,supervisor_ms\n0,2,1.5,9.9\n20,3,2.5,0.3\n") == []
    assert retest.differences(cached_csv, "seed,n_cav,return,supervisor_ms\n20,3,2.5,0.2\n") == []
    assert retest.differences(cached_csv, "seed,n_cav,return,supervisor_ms\n0,2,1.5000001,0.1\n") == \
        ["seed 0 return: 1.5000001 != cached 1.5"]
    assert retest.differences(cached_csv, "seed,n_cav,return\n0,2,1.5\n") == []  # timings moved elsewhere
    assert retest.differences(cached_csv, "seed,n_cav\n0,2\n")[0].startswith("columns")
    assert retest.differences(cached_csv, "seed,n_cav,return\n40,2,1.5\n") == ["seeds ['40'] not in the cached "
                                                                               "test.csv"]


def test_retest_cache_writes_a_shadow_and_leaves_the_cache(tmp_path, committed_run):
    """repro check --rerun's shadow cache: fresh test files, links to the rest, the cache itself untouched."""
    import shutil

    data = tmp_path / "data"
    tested, untested = committed_run(STRATIFIED["ma2c"]), committed_run(STRATIFIED["maa2c"])
    shutil.copytree(tested, data / "runs" / tested.name)
    shutil.copytree(untested, data / "runs" / untested.name, ignore=shutil.ignore_patterns("test.*"))
    before = {p: p.read_bytes() for p in data.rglob("*") if p.is_file()}
    results = retest.retest_cache(data, tmp_path / "shadow", jobs=1, progress=False)
    assert [r.run_id for r in results] == [tested.name] and results[0].equal, str(results[0])
    assert {p: p.read_bytes() for p in data.rglob("*") if p.is_file()} == before
    shadow = tmp_path / "shadow" / "runs"
    assert (shadow / tested.name / "model.pt").is_symlink() and not (shadow / tested.name / "test.csv").is_symlink()
    assert json.loads((shadow / tested.name / "test.json").read_text())["episodes"] == len(evaluate.TEST_SEEDS)
    assert sorted(p.name for p in (shadow / untested.name).iterdir()) == sorted(
        p.name for p in (data / "runs" / untested.name).iterdir())
