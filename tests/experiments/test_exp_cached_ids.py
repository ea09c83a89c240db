"""Every committed run's id is what the current code computes from its manifest's config: renaming a field,
changing a default or the hash rule cannot silently orphan the cache."""

import csv
import json
from pathlib import Path

from repro import runs
from repro.algos.config import config_class, from_manifest

DATA = Path(__file__).resolve().parents[2] / "data"


def test_every_committed_run_id_is_recomputed_equal():
    rows = list(csv.DictReader(open(DATA / "INDEX.csv")))
    assert len(rows) >= 170  # the committed cache (a missing INDEX or runs/ fails, never skips)
    wrong = []
    for row in rows:
        manifest = json.loads((DATA / "runs" / row["run_id"] / runs.MANIFEST).read_text())
        cfg = from_manifest(config_class(manifest["config"]["algo"]), manifest["config"])
        if runs.run_id(cfg) != row["run_id"] or manifest["run_id"] != row["run_id"]:
            wrong.append(row["run_id"])
    assert not wrong, wrong
