"""The decision-time pass and the deterministic run files of a supervised run (DECISIONS.md §2, issue 12)."""

import pandas as pd
import pytest

from repro import runs
from repro.algos import evaluate
from repro.algos.ma2c import TrainConfig, train
from repro.experiments import decision_time

CFG = TrainConfig(mode="easy", tn=3, episodes=20, eval_every=10)
DETERMINISTIC = (runs.TRAIN_CSV, runs.EVALS_CSV, runs.TEST_CSV, runs.TEST_JSON, runs.MODEL)


@pytest.fixture(scope="module")
def twice(tmp_path_factory):
    """The same supervised config trained and tested twice, in two directories."""
    out = []
    for name in ("a", "b"):
        d = train(CFG, tmp_path_factory.mktemp(name) / runs.run_id(CFG), progress=False)
        evaluate.test_run(d, progress=False)
        out.append(d)
    return out


def test_a_repeated_supervised_run_gives_byte_identical_files(twice):
    a, b = twice
    for name in DETERMINISTIC:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    for d in twice:  # the wall-clock times live in timing.json only
        assert "supervisor_ms" not in (d / runs.TEST_CSV).read_text()
        assert "supervisor_ms" not in (d / runs.EVALS_CSV).read_text()
        assert "supervisor_ms" not in pd.read_csv(d / runs.TRAIN_CSV).columns
        timing = runs.read_timing(d)
        assert {"train", "evals", "test"} <= set(timing)
        assert all(timing[k]["supervisor_ms_mean"] > 0 for k in ("train", "evals", "test"))


def test_decision_time_pass_replays_the_cached_episodes(twice):
    run = twice[0]
    result = decision_time.measure_run(run, episodes=3)
    steps = pd.read_csv(run / runs.TEST_CSV)["steps"].iloc[1:3].sum()
    assert result["calls"] == steps and result["episodes"] == 2  # episode 0 is the warm-up
    assert result["supervisor_ms_median"] > 0 and result["sim_step_ms_median"] > 0
    assert result["ratio"] == result["supervisor_ms_median"] / result["sim_step_ms_median"]
    measured = decision_time.measure([run], episodes=2, progress=False)
    assert [m["run_id"] for m in measured] == [run.name]
    assert runs.read_timing(run)["decision_time"]["calls"] == measured[0]["calls"]
    assert decision_time.measure([run], episodes=2, progress=False) == []  # measured already: skipped


def test_decision_time_pass_refuses_a_test_csv_the_code_does_not_replay(twice, tmp_path):
    import shutil

    run = shutil.copytree(twice[1], tmp_path / twice[1].name)
    t = pd.read_csv(run / runs.TEST_CSV)
    t.loc[0, "avg_speed"] += 1.0
    t.to_csv(run / runs.TEST_CSV, index=False)
    with pytest.raises(ValueError, match="differs from test.csv in avg_speed"):
        decision_time.measure_run(run, episodes=2)


def test_decision_time_pass_needs_a_supervised_complete_run(tmp_path):
    with pytest.raises(ValueError, match="not a complete run"):
        decision_time.measure_run(tmp_path)
    with pytest.raises(ValueError, match="one warm-up"):
        decision_time.measure_run(tmp_path, episodes=1)
