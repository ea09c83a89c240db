"""Read-only view of the run cache ``<data_dir>/runs/<run_id>/`` (torch-free, used by figures and tables).

A ``RunSpec`` is found by its exact run id where its algorithm has a torch-free config class (MA2C),
else by matching its fields against the ``config`` of every manifest. Status mirrors
``repro.algos.runs`` from the files alone: *trained* = manifest status "complete", *complete* = trained
and ``test.json`` written.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from repro.algorithms import WITH_VARIANTS
from repro.experiments.specs import RunSpec

INDEX_COLUMNS = ("run_id", "name", "algo", "mode", "reward", "w_c", "tn", "seed", "episodes", "init_from",
                 "stored_action", "supervisor_mode", "variant", "status", "wall_time_s", "collision_rate",
                 "avg_speed")
# Algorithms with two variants (DECISIONS.md §5); their runs made before the field existed are "coded"


@dataclass
class RunRecord:
    run_id: str
    path: Path
    manifest: dict

    @property
    def config(self) -> dict:
        return self.manifest.get("config", {})

    @property
    def trained(self) -> bool:
        return self.manifest.get("status") == "complete"

    @property
    def tested(self) -> bool:
        return (self.path / "test.json").exists()

    @property
    def status(self) -> str:
        if self.trained:
            return "complete" if self.tested else "trained"
        return "running"

    @property
    def parent_id(self) -> str | None:
        p = self.config.get("init_from")
        return Path(str(p)).name if p else None

    def test_summary(self) -> dict | None:
        f = self.path / "test.json"
        return json.loads(f.read_text()) if f.exists() else None

    def test_episodes(self):
        import pandas as pd

        return pd.read_csv(self.path / "test.csv")

    def evals(self):
        import pandas as pd

        f = self.path / "evals.csv"
        return pd.read_csv(f) if f.exists() else pd.DataFrame()

    def train_log(self, columns=None):
        import pandas as pd

        f = self.path / "train.csv.gz"
        return pd.read_csv(f, usecols=columns) if f.exists() else pd.DataFrame(columns=columns or [])


def read_json(path: Path) -> dict | None:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError):  # a manifest being rewritten, or a foreign directory
        return None


class Cache:
    def __init__(self, data_dir: Path | str):
        self.data_dir = Path(data_dir)
        self.runs_dir = self.data_dir / "runs"

    @cached_property
    def records(self) -> dict[str, RunRecord]:
        out = {}
        if self.runs_dir.is_dir():
            for d in sorted(self.runs_dir.iterdir()):
                m = read_json(d / "manifest.json")
                if m is not None:
                    out[d.name] = RunRecord(m.get("run_id", d.name), d, m)
        return out

    def find(self, spec: RunSpec) -> RunRecord | None:
        """The cached run of the spec (by its exact run id), or None."""
        from repro.experiments.ids import run_id

        return self.records.get(run_id(spec))

    def complete(self, spec: RunSpec) -> RunRecord | None:
        r = self.find(spec)
        return r if r is not None and r.status == "complete" else None


def atomic_write_text(path: Path, text: str) -> None:
    """Write via a temporary file + rename, so a reader (or a crash) never sees half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def index_rows(data_dir: Path | str) -> list[dict]:
    cache = Cache(data_dir)
    rows = []
    for rid, r in cache.records.items():
        cfg, t = r.config, r.test_summary() or {}
        rows.append({
            "run_id": r.run_id or rid, "name": r.manifest.get("name", ""), "algo": cfg.get("algo"),
            "mode": cfg.get("mode"), "reward": cfg.get("reward"), "w_c": cfg.get("w_c"), "tn": cfg.get("tn"),
            "seed": cfg.get("seed", r.manifest.get("seed")), "episodes": cfg.get("episodes"),
            "init_from": r.parent_id, "stored_action": _stored_action(cfg),
            "supervisor_mode": _supervisor_mode(cfg), "variant": _variant(cfg),
            "status": r.status, "wall_time_s": r.manifest.get("wall_time_s"),
            "collision_rate": (t.get("collision_rate") or {}).get("mean"),
            "avg_speed": (t.get("avg_speed") or {}).get("mean"),
        })
    return rows


def _stored_action(cfg: dict) -> str | None:
    """The learning rule of a supervised MA2C run (empty where no supervisor acts: both rules are one)."""
    if cfg.get("algo") != "ma2c" or cfg.get("tn") is None:
        return None
    return cfg.get("stored_action", "executed")  # runs made before the field existed stored a'


def _supervisor_mode(cfg: dict) -> str | None:
    """The supervisor variant of a supervised MA2C run (empty where no supervisor acts)."""
    if cfg.get("algo") != "ma2c" or cfg.get("tn") is None:
        return None
    return cfg.get("supervisor_mode", "paper")  # runs made before the field existed are paper mode


def _variant(cfg: dict) -> str | None:
    return cfg.get("variant", "coded") if cfg.get("algo") in WITH_VARIANTS else None


def write_index(data_dir: Path | str) -> Path:
    """Rewrite ``<data_dir>/INDEX.csv`` from the manifests, atomically, sorted by run id."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=INDEX_COLUMNS, lineterminator="\n")
    w.writeheader()
    for row in index_rows(data_dir):
        w.writerow({k: ("" if v is None else v) for k, v in row.items()})
    path = Path(data_dir) / "INDEX.csv"
    atomic_write_text(path, buf.getvalue())
    return path
