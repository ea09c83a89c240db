"""Fixtures for the tests that re-execute committed runs: a committed run that is missing fails, never skips."""

import dataclasses
from pathlib import Path

import pytest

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
    from repro.algos import evaluate

    def get(run: Path, **changes):
        manifest = runs.read_manifest(run)
        cfg = from_manifest(evaluate.algo_module(manifest["config"]["algo"]).TrainConfig, manifest["config"])
        if cfg.init_from is not None:
            parent = DATA / "runs" / Path(cfg.init_from).name
            assert (parent / "model.pt").is_file(), f"committed curriculum parent {parent} is missing"
            changes["init_from"] = str(parent)
        return dataclasses.replace(cfg, **changes)

    return get
