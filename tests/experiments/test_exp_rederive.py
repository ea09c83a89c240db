"""Proof that the committed cache came from this code: re-train a cached run's first 400 episodes from its
manifest and reproduce its first two evaluation points (within 1e-6)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

DATA = Path(__file__).resolve().parents[2] / "data"
METRICS = ["return", "avg_speed", "crashed", "steps", "merged", "n_cav"]


def _cached_runs() -> list[Path]:
    runs = []
    for manifest in sorted((DATA / "runs").glob("*/manifest.json")):
        m = json.loads(manifest.read_text())
        if m.get("status") == "complete" and m["config"].get("algo") == "ma2c" and m["config"]["episodes"] >= 400:
            runs.append(manifest.parent)
    return runs


@pytest.mark.slow
@pytest.mark.parametrize("pick", ["scratch", "curriculum", "supervised"])
def test_cached_run_rederives(pick, tmp_path):
    from repro.algos.config import TrainConfig
    from repro.algos.ma2c import train

    configs = {r: json.loads((r / "manifest.json").read_text())["config"] for r in _cached_runs()}
    wanted = {"scratch": lambda c: c["init_from"] is None and c["tn"] is None,
              "curriculum": lambda c: c["init_from"] is not None and c["tn"] is None,
              "supervised": lambda c: c["init_from"] is None and c["tn"] is not None}[pick]
    runs = [r for r, c in configs.items() if wanted(c)]
    if not runs:
        pytest.skip(f"no complete cached {pick} run in data/runs yet")
    run = runs[0]
    config = json.loads((run / "manifest.json").read_text())["config"]
    if config["init_from"] is not None:  # the parent lives in this checkout's cache, wherever it was trained
        config["init_from"] = str(DATA / "runs" / Path(config["init_from"]).name)
    config["episodes"] = 400
    out = train(TrainConfig(**config), tmp_path / run.name, progress=False)

    cached = pd.read_csv(run / "evals.csv")
    fresh = pd.read_csv(out / "evals.csv")
    cached = cached[cached.train_episode <= 400].reset_index(drop=True)
    assert list(fresh.train_episode.unique()) == [200, 400]
    assert len(fresh) == len(cached) > 0
    for col in METRICS:
        diff = (fresh[col].astype(float) - cached[col].astype(float)).abs().max()
        assert diff <= 1e-6, f"{run.name}: {col} differs by {diff}"
