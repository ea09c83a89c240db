"""The committed cache keeps every headline number inside its band in data/tolerances.toml."""

from pathlib import Path

import pytest

from repro.experiments import tolerances

ROOT = Path(__file__).resolve().parents[2]
BOUNDS = ROOT / "data" / "tolerances.toml"


def test_committed_cache_within_tolerances():
    if not BOUNDS.exists():
        pytest.skip("no data/tolerances.toml committed yet")
    assert tolerances.load(BOUNDS), "the tolerance file bounds nothing"
    violations = tolerances.check(ROOT / "data", path=BOUNDS)
    assert not violations, "; ".join(str(v) for v in violations)
