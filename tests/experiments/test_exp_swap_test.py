"""Swapping the test-time supervisor: with the run's own horizon it is exactly the run's final test."""

import json
from pathlib import Path

import pytest

from repro.experiments.swap_test import swap_test

DATA = Path(__file__).resolve().parents[2] / "data"


def _cached(name_prefix: str) -> Path | None:
    found = sorted(p for p in (DATA / "runs").glob(f"{name_prefix}-*") if (p / "test.json").is_file())
    return found[0] if found else None


def test_own_horizon_reproduces_the_cached_test():
    run = _cached("ma2c-easy-local-wc200-tn3-s0")
    if run is None:
        pytest.skip("cached Easy T_n=3 run not in data/ yet")
    cached = json.loads((run / "test.json").read_text())
    ours = swap_test(run, tn=3)
    assert (ours["trained_tn"], ours["tested_tn"]) == (3, 3)
    for key in ("collision_rate", "avg_speed", "return"):
        assert ours[key] == cached[key]
    assert ours["interventions_mean"] == cached["interventions_mean"]


def test_without_supervisor_nothing_is_replaced():
    run = _cached("ma2c-easy-local-wc200-tn3-s0")
    if run is None:
        pytest.skip("cached Easy T_n=3 run not in data/ yet")
    ours = swap_test(run, tn=None)
    assert ours["tested_tn"] is None and ours["interventions_mean"] == 0.0 and ours["supervisor_ms_mean"] == 0.0


def test_untrained_directory_is_refused(tmp_path):
    with pytest.raises(ValueError, match="not a trained run"):
        swap_test(tmp_path, tn=8)
