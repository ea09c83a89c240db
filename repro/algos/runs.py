"""The run directory: one training run and everything measured on it.

This is the contract with the artifact pipeline (``repro.experiments``); the names are fixed:

- ``manifest.json``  who/what/where: run id, config, config hash, status "running" | "complete",
  versions, git sha, machine, episodes done, wall time, steps/s, created/finished timestamps;
- ``train.csv.gz``   one row per training episode (:data:`TRAIN_COLUMNS`; floats to 8 significant digits,
  which keeps a 20,000-episode log near 0.5 MB; the checkpoint keeps them exact); written when training
  finishes (a running run's rows so far are in checkpoint.pt);
- ``evals.csv``      one row per evaluation episode during training (:data:`EVAL_COLUMNS`; rewritten at every
  checkpoint, so a running run shows its learning curve);
- ``model.pt``       the final weights (a ``state_dict``; none for an evaluation-only run, whose manifest has
  ``"eval_only": true``);
- ``checkpoint.pt``  model, optimiser, generator state, episodes done and the rows so far (for resuming);
- ``test.csv`` / ``test.json``  the final test (:data:`TEST_COLUMNS`; written by ``repro.algos.evaluate``).

A run is identified by ``run_id(cfg) = f"{run_name(cfg)}-{config_hash(cfg)}"``: a readable name plus
8 hex digits of the SHA-256 of the canonical JSON of every config field, where ``init_from`` (the
curriculum parent's directory) is replaced by the parent's run id (its directory name), so the hash
does not depend on where the data lives.  Every file is written atomically (temp file + ``os.replace``).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import gzip
import hashlib
import io
import json
import os
import platform
import subprocess
import tempfile
from pathlib import Path

MANIFEST = "manifest.json"
TRAIN_CSV = "train.csv.gz"
EVALS_CSV = "evals.csv"
MODEL = "model.pt"
CHECKPOINT = "checkpoint.pt"
TEST_CSV = "test.csv"
TEST_JSON = "test.json"

EPISODE_METRICS = ("return", "avg_speed", "crashed", "steps", "merged", "interventions", "supervisor_ms")
TRAIN_FLOAT_FORMAT = "%.8g"
TRAIN_COLUMNS = ("episode", "n_cav", "steps", "return", "avg_speed", "crashed", "merged", "interventions",
                 "supervisor_ms", "loss", "entropy")
EVAL_COLUMNS = ("train_episode", "eval_index", "seed", "n_cav", "return", "avg_speed", "crashed", "steps",
                "merged", "interventions", "supervisor_ms")
TEST_COLUMNS = ("seed", "n_cav", "return", "avg_speed", "crashed", "steps", "merged", "interventions",
                "supervisor_ms")


# --- identity ---------------------------------------------------------------------------------------
def semantic_config(cfg) -> dict:
    """Every config field, with ``init_from`` reduced to the parent's run id (its directory name)."""
    from repro.algos.config import LATER_FIELDS

    d = dataclasses.asdict(cfg)
    for key, default in LATER_FIELDS.items():
        if key in d and d[key] == default:
            del d[key]
    if d.get("tn", 0) is None:  # without a supervisor the proposed action is the executed one
        d.pop("stored_action", None)
    if d.get("init_from") is not None:
        d["init_from"] = Path(str(d["init_from"])).name
    return d


def config_hash(cfg) -> str:
    """8 hex chars of the SHA-256 of the canonical JSON of :func:`semantic_config`."""
    text = json.dumps(semantic_config(cfg), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def run_name(cfg) -> str:
    """Readable name, e.g. ``ma2c-hard-local-wc200-tn8-s0`` (``-cur`` appended for curriculum runs,
    ``-lanes2`` for the multiple through-lane scenario, ``-standard`` for a benchmark's standard variant)."""
    parts = [cfg.algo, cfg.mode, cfg.reward, f"wc{cfg.w_c:g}"]
    if cfg.tn is not None:
        parts.append(f"tn{cfg.tn}")
    if getattr(cfg, "lanes", 1) != 1:
        parts.append(f"lanes{cfg.lanes}")
    if getattr(cfg, "w_l", None) is not None:
        parts.append(f"wl{cfg.w_l:g}")
    if cfg.tn is not None and getattr(cfg, "stored_action", "executed") != "executed":
        parts.append(f"store-{cfg.stored_action}")
    if getattr(cfg, "variant", "coded") != "coded":  # the benchmarks' standard variant (DECISIONS.md §5)
        parts.append(cfg.variant)
    parts.append(f"s{cfg.seed}")
    if cfg.init_from is not None:
        parts.append("cur")
    return "-".join(parts)


def run_id(cfg) -> str:
    return f"{run_name(cfg)}-{config_hash(cfg)}"


# --- atomic writes ------------------------------------------------------------------------------------
def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to a temp file beside ``path``, then ``os.replace`` it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; run files are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def atomic_write_json(path, obj) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def csv_text(columns: dict, order, float_format: str | None = None) -> str:
    """CSV of a column dict (lists of equal length) in the column ``order``; floats round-trip exactly
    unless a ``float_format`` (e.g. "%.8g") is given."""
    import pandas as pd

    frame = pd.DataFrame({c: list(columns[c]) for c in order}, columns=list(order))
    return frame.to_csv(index=False, float_format=float_format)


def atomic_write_csv(path, columns: dict, order, float_format: str | None = None) -> Path:
    """Write columns as CSV (gzip with a fixed header when ``path`` ends in .gz: reproducible bytes)."""
    data = csv_text(columns, order, float_format).encode()
    if str(path).endswith(".gz"):
        data = gzip.compress(data, compresslevel=6, mtime=0)
    return atomic_write_bytes(path, data)


def atomic_torch_save(path, obj) -> Path:
    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    return atomic_write_bytes(path, buf.getvalue())


# --- provenance ---------------------------------------------------------------------------------------
def _dist_version(name: str):
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def versions() -> dict:
    import numpy
    import torch

    import repro

    try:
        import numba

        numba_v = numba.__version__
    except ImportError:  # pragma: no cover - numba is a dependency
        numba_v = None
    return {"python": platform.python_version(), "torch": torch.__version__, "numpy": numpy.__version__,
            "numba": numba_v, "highway_env": _dist_version("highway-env"), "repro": repro.__version__}


def git_sha() -> str | None:
    """``git rev-parse HEAD`` of the source tree holding this package, or None."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    sha = out.stdout.strip()
    return sha if out.returncode == 0 and sha else None


def machine() -> dict:
    return {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count()}


def utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def new_manifest(cfg) -> dict:
    return {
        "run_id": run_id(cfg),
        "name": run_name(cfg),
        "config": dataclasses.asdict(cfg),
        "config_hash": config_hash(cfg),
        "seed": cfg.seed,
        "status": "running",
        "versions": versions(),
        "git_sha": git_sha(),
        "machine": machine(),
        "episodes_done": 0,
        "wall_time_s": 0.0,
        "steps_per_s": None,
        "created": utc_now(),
        "finished": None,
    }


# --- reading ------------------------------------------------------------------------------------------
def read_manifest(run_dir) -> dict | None:
    """The run's manifest, or None when there is none."""
    p = Path(run_dir) / MANIFEST
    if not p.is_file():
        return None
    with open(p) as f:
        return json.load(f)


def read_own_manifest(run_dir, cfg) -> dict | None:
    """The manifest of ``run_dir`` (None for a new run), after checking it holds ``cfg``'s run."""
    manifest = read_manifest(run_dir)
    if manifest is not None and manifest.get("config_hash") != config_hash(cfg):
        raise ValueError(f"{run_dir} holds run {manifest.get('run_id')}, not {run_id(cfg)}")
    return manifest


def is_trained(run_dir) -> bool:
    """Training finished: manifest status "complete" and model.pt present (an evaluation-only algorithm,
    the MPC, has no model: its manifest says ``"eval_only": true``)."""
    m = read_manifest(run_dir)
    return m is not None and m.get("status") == "complete" and (m.get("eval_only") is True
                                                                 or (Path(run_dir) / MODEL).is_file())


def is_complete(run_dir) -> bool:
    """Trained and tested (test.json present)."""
    return is_trained(run_dir) and (Path(run_dir) / TEST_JSON).is_file()
