"""Read-only view of the run cache ``<data_dir>/runs/<run_id>/`` (torch-free, used by figures and tables), and
``INDEX.csv``: one row per cached run; the run directories no artifact declares (:func:`orphans`).

A ``RunSpec`` is found by its run id; each run is read as a ``repro.runs.RunRecord`` (its status is the run
contract's ``RunStatus``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from repro import algorithms, runs
from repro.errors import DamagedFileError
from repro.experiments.specs import RunSpec
from repro.runs import RunRecord, RunStatus

INDEX = "INDEX.csv"
INDEX_COLUMNS = ("run_id", "name", "algo", "mode", "reward", "w_c", "tn", "seed", "episodes", "init_from",
                 "stored_action", "supervisor_mode", "variant", "status", "collision_rate", "avg_speed")
# No wall-clock column: INDEX.csv is a function of the runs' results (timings stay in each run's manifest and
# timing.json), so the same runs give the same INDEX.csv on any machine.


class Cache:
    def __init__(self, data_dir: Path | str):
        self.data_dir = Path(data_dir)
        self.runs_dir = self.data_dir / "runs"

    @cached_property
    def records(self) -> dict[str, RunRecord]:
        """Directory name -> record of every run directory with a readable manifest."""
        out = {}
        if self.runs_dir.is_dir():
            for d in sorted(self.runs_dir.iterdir()):
                if (r := RunRecord.read(d)) is not None:
                    out[d.name] = r
        return out

    def find(self, spec: RunSpec) -> RunRecord | None:
        """The cached run of the spec (by its exact run id), or None.  Reads that run's directory only (a figure
        of one run need not read the manifests of the whole cache), or the listing once it was read."""
        if "records" in self.__dict__:
            return self.records.get(spec.run_id)
        d = self.runs_dir / spec.run_id
        return RunRecord.read(d) if d.is_dir() else None

    def find_intact(self, spec: RunSpec) -> RunRecord | None:
        """:meth:`find`, raising the ``DamagedFileError`` of a run whose manifest is unreadable (a reader must
        not call it missing)."""
        r = self.find(spec)
        if r is None and (self.runs_dir / spec.run_id / runs.MANIFEST).exists():
            runs.read_manifest(self.runs_dir / spec.run_id)  # unreadable: its DamagedFileError
        if r is not None and r.manifest.get("status") == RunStatus.COMPLETE and r.status is RunStatus.RUNNING:
            raise DamagedFileError(r.path / runs.MODEL, "no such file, its manifest says the training is complete",
                                   runs.retrain_fix(r.path), state="missing")
        return r

    def complete(self, spec: RunSpec) -> RunRecord | None:
        r = self.find(spec)
        return r if r is not None and r.status is RunStatus.COMPLETE else None


def run_dirs(data_dir: Path | str, names=None) -> list[Path]:
    """The run directories of the cache (every one, or those ``names``: run ids or paths of run directories);
    ``ReproUsageError`` for a name that is neither."""
    from repro.errors import ReproUsageError

    runs_dir = Path(data_dir) / "runs"
    if not names:
        return sorted(d for d in runs_dir.iterdir() if d.is_dir()) if runs_dir.is_dir() else []
    out = []
    for name in names:
        d = Path(name) if Path(name).is_dir() else runs_dir / str(name)
        if not d.is_dir():
            raise ReproUsageError(f"{name} is neither a run directory nor a run id of {runs_dir}")
        out.append(d)
    return out


def verify(dirs, on_run=None) -> dict[str, list[DamagedFileError]]:
    """Run directory name -> its damaged files (:func:`repro.runs.validate_run`) of every damaged run of
    ``dirs``; ``on_run()`` after each run (a progress bar)."""
    out = {}
    for d in dirs:
        if damaged := runs.validate_run(d):
            out[d.name] = damaged
        if on_run is not None:
            on_run()
    return out


@dataclass(frozen=True)
class Orphan:
    """A run directory no artifact declares: its path, the bytes of its files, the pid training in it (or None)."""

    path: Path
    size: int
    training_pid: int | None


def _size(directory: Path) -> int:
    """Bytes of the files under ``directory`` (symbolic links not followed)."""
    return sum(p.lstat().st_size for p in directory.rglob("*") if not p.is_dir() or p.is_symlink())


def orphans(data_dir: Path | str, declared_ids) -> list[Orphan]:
    """The run directories of the cache whose name is none of ``declared_ids``
    (:func:`repro.experiments.registry.declared_runs`' run ids), largest first (ties by name)."""
    declared = frozenset(declared_ids)
    found = [Orphan(d, _size(d), runs.lock_holder(d)) for d in run_dirs(data_dir) if d.name not in declared]
    return sorted(found, key=lambda o: (-o.size, o.path.name))


def delete_orphans(data_dir: Path | str, found: list[Orphan]) -> list[Orphan]:
    """Delete the run directories ``found`` except those a live process is training in; the deleted ones.
    INDEX.csv is rewritten when there was one (it lists the cached runs)."""
    import shutil

    deleted = []
    for o in found:
        if o.training_pid is None:
            shutil.rmtree(o.path)
            deleted.append(o)
    if deleted and (Path(data_dir) / INDEX).exists():
        write_index(data_dir)
    return deleted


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
            "status": r.status,
            "collision_rate": (t.get("collision_rate") or {}).get("mean"),
            "avg_speed": (t.get("avg_speed") or {}).get("mean"),
        })
    return rows


def _stored_action(cfg: dict) -> str | None:
    """The learning rule of a supervised run (empty where no supervisor acts: both rules are one; only an
    algorithm whose row allows the supervisor has a horizon)."""
    if cfg.get("tn") is None:
        return None
    return cfg.get("stored_action", runs.LATER_FIELDS["stored_action"])  # a run made before the field stored a'


def _supervisor_mode(cfg: dict) -> str | None:
    """The supervisor variant of a supervised run (empty where no supervisor acts)."""
    if cfg.get("tn") is None:
        return None
    return cfg.get("supervisor_mode", runs.LATER_FIELDS["supervisor_mode"])


def _variant(cfg: dict) -> str | None:
    return cfg.get("variant", runs.LATER_FIELDS["variant"]) if cfg.get("algo") in algorithms.WITH_VARIANTS else None


def write_index(data_dir: Path | str) -> Path:
    """Rewrite ``<data_dir>/INDEX.csv`` from the manifests, atomically, sorted by run id (an INDEX.csv that is
    up to date is not written: a complete cache needs no write access)."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=INDEX_COLUMNS, lineterminator="\n")
    w.writeheader()
    for row in index_rows(data_dir):
        w.writerow({k: ("" if v is None else v) for k, v in row.items()})
    return runs.write_if_changed(Path(data_dir) / INDEX, buf.getvalue())
