"""The committed cache holds what the claims are decided on (DECISIONS.md §2): a complete high-power test set for
every run of an artifact with ``power`` (Tables I-III, Fig. 11-14 and 16, tableS6), and the 10-seed baseline."""

import csv
from pathlib import Path

import pandas as pd

from repro import runs
from repro.experiments import registry
from repro.experiments.cache import Cache
from repro.protocol import power_seeds

DATA = Path(__file__).resolve().parents[2] / "data"


def test_every_run_of_a_power_artifact_has_its_complete_power_test():
    cache = Cache(DATA)
    specs = {s for a in registry.ARTIFACTS.values() if a.power for s in a.specs()}
    missing, short = [], []
    for s in sorted(specs, key=lambda s: s.run_id):
        rec = cache.find(s)
        f = None if rec is None else rec.path / runs.POWER_CSV
        if f is None or not f.is_file():
            missing.append(s.run_id)
        elif pd.read_csv(f)["seed"].tolist() != list(power_seeds(s.config.algo)):
            short.append(s.run_id)
    assert len(specs) >= 246 and not missing and not short, (missing[:5], short[:5])


def test_the_baseline_has_the_ten_seeds_of_table3():
    index = {r["run_id"]: r for r in csv.DictReader(open(DATA / "INDEX.csv"))}
    groups = {(g.mode, g.label): g for g in registry.get("tableS6").groups}
    for mode in ("easy", "medium", "hard"):
        bs = groups[(mode, "bs")].specs
        assert [s.config.seed for s in bs] == list(registry.HEADLINE_SEEDS)
        assert all(index.get(s.run_id, {}).get("status") == "complete" for s in bs), mode
