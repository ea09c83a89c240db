"""The high-power test set (DECISIONS.md §2): seeds, resumable chunks, byte-identical files, and its rows
re-derived from committed runs (each episode on its own policy stream, so any subset re-plays alone)."""

import shutil
from pathlib import Path

import pandas as pd
import pytest

from repro import protocol, runs
from repro.algos import evaluate
from repro.cli import main

DATA = Path(__file__).resolve().parents[2] / "data"


@pytest.fixture
def committed_run():
    """``committed_run(run_id)``: a committed run directory (a missing one fails, never skips)."""

    def get(run_id: str) -> Path:
        run = DATA / "runs" / run_id
        assert (run / runs.MANIFEST).is_file() and (run / runs.MODEL).is_file(), f"committed run {run} is missing"
        return run

    return get


# a supervised Hard run (Table II / III), an unsupervised Medium baseline (Table I / II) and a benchmark
COMMITTED = ("ma2c-hard-local-wc200-tn8-store-proposed-s0-cur-24a9c775", "ma2c-medium-local-wc200-s0-2fc43ec6",
             "mappo-hard-global-wc200-standard-s0-b2e7ef5b")


def test_power_seeds_are_disjoint_from_the_papers_and_the_mpc_plays_200():
    assert len(evaluate.POWER_SEEDS) == 500 and not set(evaluate.POWER_SEEDS) & set(evaluate.TEST_SEEDS)
    assert not set(evaluate.POWER_SEEDS) & set(evaluate.EVAL_SEEDS)
    assert evaluate.power_seeds("ma2c") == evaluate.POWER_SEEDS
    assert evaluate.power_seeds("mpc") == evaluate.POWER_SEEDS[:200]
    assert evaluate.STREAM_POWER not in (evaluate.STREAM_INIT, evaluate.STREAM_TRAIN, evaluate.STREAM_EVAL,
                                         evaluate.STREAM_TEST, 4)  # 4: MAACKTR's Fisher noise, the rollouts


@pytest.mark.parametrize("run_id", COMMITTED)
def test_committed_power_rows_rederive_exactly(committed_run, run_id):
    run = committed_run(run_id)
    if not (run / runs.POWER_CSV).exists():
        pytest.fail(f"{run / runs.POWER_CSV} is not committed (repro sweep claims plays it)")
    cached = pd.read_csv(run / runs.POWER_CSV, dtype=str, keep_default_na=False)
    # episodes 0, 1 and 499: each re-plays alone, whatever precedes it
    picks = [0, 1, len(cached) - 1]
    rows = evaluate.power_rows(run, [int(cached.loc[i, "seed"]) for i in picks])
    fresh = pd.read_csv(pd.io.common.StringIO(runs.csv_text({k: [r[k] for r in rows] for k in runs.TEST_COLUMNS},
                                                             runs.TEST_COLUMNS)), dtype=str, keep_default_na=False)
    pd.testing.assert_frame_equal(fresh, cached.iloc[picks].reset_index(drop=True))


def test_the_power_set_resumes_byte_identical(tmp_path, committed_run, monkeypatch):
    monkeypatch.setattr(protocol, "POWER_SEEDS", protocol.POWER_SEEDS[:7])
    monkeypatch.setattr(runs, "POWER_EPISODES", 7)  # the run contract's row count of the shortened set
    src = committed_run(COMMITTED[0])
    whole, resumed = tmp_path / "whole", tmp_path / "resumed"
    for d in (whole, resumed):
        shutil.copytree(src, d, ignore=shutil.ignore_patterns(runs.POWER_CSV, runs.POWER_PARTIAL_CSV))
    evaluate.power_test_run(whole, progress=False)
    # an interrupted set: 3 finished episodes in the partial file, the rest played on resume in other chunks
    part = evaluate.power_rows(resumed, protocol.POWER_SEEDS[:3])
    runs.atomic_write_csv(resumed / runs.POWER_PARTIAL_CSV, {k: [r[k] for r in part] for k in runs.TEST_COLUMNS},
                          runs.TEST_COLUMNS)
    summary = evaluate.power_test_run(resumed, progress=False, chunk=2)
    assert (whole / runs.POWER_CSV).read_bytes() == (resumed / runs.POWER_CSV).read_bytes()
    assert not (resumed / runs.POWER_PARTIAL_CSV).exists() and summary["episodes"] == 7
    assert (src / runs.TEST_CSV).read_bytes() == (resumed / runs.TEST_CSV).read_bytes()  # the paper's test untouched
    assert "test_power" in runs.read_timing(resumed)  # wall-clock time only in timing.json
    assert "supervisor_ms" not in (resumed / runs.POWER_CSV).read_text()


def test_repro_eval_test_set_power(tmp_path, committed_run, monkeypatch, capsys):
    monkeypatch.setattr(protocol, "POWER_SEEDS", protocol.POWER_SEEDS[:3])
    monkeypatch.setattr(runs, "POWER_EPISODES", 3)
    run = tmp_path / "run"
    shutil.copytree(committed_run(COMMITTED[1]), run,
                    ignore=shutil.ignore_patterns(runs.POWER_CSV, runs.POWER_PARTIAL_CSV))
    assert main(["eval", str(run), "--test-set", "power", "--no-progress"]) == 0
    assert '"episodes": 3' in capsys.readouterr().out and len(pd.read_csv(run / runs.POWER_CSV)) == 3
    assert main(["eval", str(run), "--test-set", "power", "--no-progress"]) == 0  # cached: says so
    assert "cached result" in capsys.readouterr().err
    assert main(["eval", str(run), "--test-set", "huge"]) == 2
    assert "--test-set takes paper or power" in capsys.readouterr().err
    assert main(["eval", str(run), "--test-set", "power", "--tn", "3"]) == 2
    pd.read_csv(run / runs.POWER_CSV).head(2).to_csv(run / runs.POWER_CSV, index=False)  # a truncated set
    capsys.readouterr()
    assert main(["eval", str(run), "--test-set", "power", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {run / runs.POWER_CSV} is damaged (2 rows, its run declares 3)"), err
