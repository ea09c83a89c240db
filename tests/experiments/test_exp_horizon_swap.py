"""Swapping the test-time supervisor: with the run's own horizon it is exactly the run's final test."""

import json
from pathlib import Path

import pytest

from repro.experiments.horizon_swap import evaluate_with_horizon

DATA = Path(__file__).resolve().parents[2] / "data"


def _cached(name_prefix: str) -> Path:
    found = sorted(p for p in (DATA / "runs").glob(f"{name_prefix}-*") if (p / "test.json").is_file())
    assert found, f"committed run {name_prefix} missing from {DATA / 'runs'}"
    return found[0]


def _same_test(run: Path, tn):
    cached = json.loads((run / "test.json").read_text())
    ours = evaluate_with_horizon(run, tn=tn)
    assert (ours["trained_tn"], ours["tested_tn"]) == (tn, tn)
    for key in ("collision_rate", "avg_speed", "return", "merge_rate", "interventions_mean"):
        assert ours[key] == cached[key], key


def test_own_horizon_reproduces_the_cached_test():
    _same_test(_cached("ma2c-easy-local-wc200-tn3-s0"), 3)


def test_own_horizon_reproduces_a_two_lane_runs_test():
    # the swap builds the run's own env: two through lanes, N = 8 observation (a one-lane env cannot even
    # feed this policy)
    _same_test(_cached("ma2c-easy-local-wc200-tn8-lanes2-s0"), 8)


def test_without_supervisor_nothing_is_replaced():
    ours = evaluate_with_horizon(_cached("ma2c-easy-local-wc200-tn3-s0"), tn=None)
    assert ours["tested_tn"] is None and ours["interventions_mean"] == 0.0


def test_untrained_directory_is_refused(tmp_path):
    with pytest.raises(ValueError, match="not a trained run"):
        evaluate_with_horizon(tmp_path, tn=8)


def test_the_supervisor_mode_is_swapped_with_the_horizon(monkeypatch):
    """--supervisor-mode legacy tests the policy under the authors' supervisor (default: the run's own mode)."""
    from repro import envs

    seen = []
    real = envs.make_env

    def spy(task):
        seen.append((task.tn, task.supervisor_mode))
        return real(task)

    monkeypatch.setattr(envs, "make_env", spy)
    run = _cached("ma2c-easy-local-wc200-tn3-s0")
    out = evaluate_with_horizon(run, tn=8, supervisor_mode="legacy")
    assert seen[-1] == (8, "legacy") and out["tested_supervisor_mode"] == "legacy"
    assert evaluate_with_horizon(run, tn=None)["tested_supervisor_mode"] is None
    assert seen[-1][0] is None


def _supervisor_alone_rows():
    import pandas as pd

    from repro.experiments.horizon_swap import SUPERVISOR_ALONE_CSV

    path = DATA / SUPERVISOR_ALONE_CSV
    if not path.is_file():
        pytest.skip(f"{path} not committed")
    return pd.read_csv(path)


def test_supervisor_alone_covers_every_bs_run_mode_and_horizon():
    from repro.experiments import registry
    from repro.experiments.horizon_swap import SUPERVISOR_ALONE_COLUMNS

    df = _supervisor_alone_rows()
    assert tuple(df.columns) == SUPERVISOR_ALONE_COLUMNS and (df.episodes == 30).all()
    bs = {g.mode for g in registry.get("table2").groups if g.label == "bs"}
    assert set(df["mode"]) == bs and df.groupby(["supervisor_mode", "tested_tn"]).size().eq(3 * len(bs)).all()
    assert set(df.supervisor_mode) == {"paper", "legacy"} and set(df.tested_tn) == set(registry.T_N)


@pytest.mark.slow
def test_supervisor_alone_rows_are_re_derived():
    """One committed row per supervisor mode, recomputed: the Hard bs run of seed 0 at T_n = 8."""
    df = _supervisor_alone_rows()
    for mode in ("paper", "legacy"):
        row = df[(df.supervisor_mode == mode) & (df.tested_tn == 8) & (df["mode"] == "hard") & (df.seed == 0)].iloc[0]
        ours = evaluate_with_horizon(DATA / "runs" / row.run_id, 8, mode)
        assert (ours["collision_rate"]["mean"], ours["avg_speed"]["mean"], ours["interventions_mean"]) == \
            (row.collision_rate, row.avg_speed, row.interventions_mean), mode
