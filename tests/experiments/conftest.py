"""Fixtures for the tests that re-execute committed runs: a committed run that is missing fails, never skips."""

import dataclasses
from pathlib import Path

import pytest

from repro import algorithms
from repro.algos.config import from_manifest

DATA = Path(__file__).resolve().parents[2] / "data"


@pytest.fixture
def committed_run():
    """``committed_run(run_id)``: the committed run directory (its manifest and test.csv must be there)."""

    def get(run_id: str) -> Path:
        run = DATA / "runs" / run_id
        for name in ("manifest.json", "test.csv"):
            assert (run / name).is_file(), f"committed file {run / name} is missing"
        return run

    return get


@pytest.fixture
def committed_config():
    """``committed_config(run, **changes)``: the run's config as its manifest records it
    (``repro.algos.config.from_manifest``), with ``changes``; a curriculum parent is this checkout's copy."""
    from repro import runs

    def get(run: Path, **changes):
        manifest = runs.read_manifest(run)
        cfg = from_manifest(algorithms.get(manifest["config"]["algo"]).config_class(), manifest["config"])
        if cfg.init_from is not None:
            parent = DATA / "runs" / Path(cfg.init_from).name
            assert (parent / "model.pt").is_file(), f"committed curriculum parent {parent} is missing"
            changes["init_from"] = str(parent)
        return dataclasses.replace(cfg, **changes)

    return get


NUMERICS_EPISODES = 10


@pytest.fixture
def other_numerics(committed_config, tmp_path):
    """``other_numerics(run)``: None when this machine computes as the one that trained the run (its first 10
    episodes re-train to the log as written, learner statistics included), else why not: their learner
    statistics agree within float32 noise only (retest.training_log_differences), another CPU's kernels.  On
    another CPU a few hundred updates can flip a sampled action and part the trajectories, so a long
    re-derivation that differs is then not a defect of the code.  Anything beyond float32 noise fails here."""
    from repro import runs
    from repro.experiments import retest

    def check(run: Path) -> str | None:
        cfg = committed_config(run, episodes=NUMERICS_EPISODES)
        out = algorithms.get(cfg.algo).train_entry()(cfg, tmp_path / f"numerics-{run.name}", progress=False)
        fresh, cached = runs.read_csv_text(out / runs.TRAIN_CSV), runs.read_csv_text(run / runs.TRAIN_CSV)
        if cached.startswith(fresh):
            return None
        diffs = retest.training_log_differences(cached, fresh)
        assert diffs == [], f"{run.name}: {diffs}"
        return (f"{run.name} was trained on a CPU whose float32 kernels round differently from this one's (its "
                "first episodes agree within retest.LEARNER_RTOL only), and the trajectories parted")

    return check
