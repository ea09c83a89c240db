"""The coded variants of MAPPO and MAACKTR are the implementations the cached runs came from: every cached
benchmark run keeps its id when its manifest is read back (a run made before the variants existed is coded),
and re-training a cached coded run's first 400 episodes from its manifest reproduces its first two evaluation
points exactly (on the machine type that trained it: conftest.other_numerics)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from repro import runs
from repro.algorithms import WITH_VARIANTS as VARIANT_ALGOS
from repro.algos.config import CONFIGS, from_manifest

DATA = Path(__file__).resolve().parents[2] / "data"
METRICS = ["return", "avg_speed", "crashed", "steps", "merged", "n_cav", "seed"]


def _cached(algo: str) -> list[dict]:
    out = []
    for manifest in sorted((DATA / "runs").glob(f"{algo}-*/manifest.json")):
        m = json.loads(manifest.read_text())
        if m.get("status") == "complete":
            out.append(m)
    return out


@pytest.mark.parametrize("algo", VARIANT_ALGOS)
def test_cached_benchmark_runs_keep_their_ids(algo):
    cached = _cached(algo)
    if not cached:
        pytest.skip(f"no complete cached {algo} run in data/runs")
    for m in cached:
        cfg = from_manifest(CONFIGS[algo], m["config"])
        assert cfg.variant == m["config"].get("variant", "coded")
        assert runs.run_id(cfg) == m["run_id"] == Path(m["run_id"]).name
    coded = [m for m in cached if m["config"].get("variant", "coded") == "coded"]
    for m in coded:  # the coded config of today hashes exactly the fields those runs had
        assert set(runs.semantic_config(from_manifest(CONFIGS[algo], m["config"]))) == set(m["config"])


@pytest.mark.slow
@pytest.mark.parametrize("algo", VARIANT_ALGOS)
def test_cached_coded_run_rederives(algo, tmp_path, other_numerics):
    from repro import algorithms

    coded = [m for m in _cached(algo) if m["config"].get("variant", "coded") == "coded"
             and m["config"]["mode"] == "easy" and m["config"]["episodes"] >= 400]
    if not coded:
        pytest.skip(f"no complete cached coded Easy {algo} run in data/runs")
    m = coded[0]
    config = {**m["config"], "episodes": 400}
    train = algorithms.get(algo).train_entry()
    out = train(from_manifest(CONFIGS[algo], config), tmp_path / m["run_id"], progress=False)
    cached = pd.read_csv(DATA / "runs" / m["run_id"] / "evals.csv")
    fresh = pd.read_csv(out / "evals.csv")
    cached = cached[cached.train_episode <= 400].reset_index(drop=True)
    assert list(fresh.train_episode.unique()) == [200, 400] and len(fresh) == len(cached) == 6
    if not fresh[METRICS].equals(cached[METRICS]) and (why := other_numerics(DATA / "runs" / m["run_id"])):
        pytest.skip(why)
    pd.testing.assert_frame_equal(fresh[METRICS], cached[METRICS], check_exact=True)
