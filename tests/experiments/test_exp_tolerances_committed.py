"""The committed cache keeps every headline number inside its band in data/tolerances.toml."""

from pathlib import Path

from repro.experiments import tolerances

ROOT = Path(__file__).resolve().parents[2]
BOUNDS = ROOT / "data" / "tolerances.toml"


def test_committed_cache_within_tolerances():
    assert BOUNDS.is_file(), f"committed {BOUNDS} is missing"
    assert tolerances.load(BOUNDS), "the tolerance file bounds nothing"
    violations = tolerances.check(ROOT / "data", path=BOUNDS)
    assert not violations, "; ".join(str(v) for v in violations)
