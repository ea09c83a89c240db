"""RunSpec -> TrainConfig -> run id, exactly as ``repro.algos.runs.run_id`` names run directories.

For MA2C and the benchmarks (MARL and MPC) the config classes (``repro.algos.config``) and ``runs.run_id`` are
torch-free, so figures find their runs by exact id. An algorithm without a torch-free config class falls
back to the cache's field matching (``Cache.find``) when drawing, and imports its module only to train.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from repro import algorithms
from repro.experiments.specs import KEY_FIELDS, RunSpec


def config_class(algo: str, light_only: bool = False):
    """The algorithm's config class (repro.algorithms; every one imports without torch, so ``light_only``
    changes nothing)."""
    return algorithms.get(algo).config_class()


def train_config(spec: RunSpec, data_dir: Path | str = Path("data"), light_only: bool = False):
    """The TrainConfig of a spec; ``init_from`` = the parent's run directory under ``data_dir``."""
    cls = config_class(spec.algo, light_only)
    if cls is None:
        return None
    kw = {k: getattr(spec, k) for k in KEY_FIELDS} | dict(spec.extra)
    if spec.parent is not None:
        pid = run_id(spec.parent, light_only)
        if pid is None:
            return None
        kw["init_from"] = str(Path(data_dir) / "runs" / pid)
    return cls(**kw)


@lru_cache(maxsize=8192)
def run_id(spec: RunSpec, light_only: bool = False) -> str | None:
    """``runs.run_id`` of the spec's config (independent of the data directory), or None."""
    cfg = train_config(spec, light_only=light_only)
    if cfg is None:
        return None
    from repro.algos.runs import run_id as rid

    return rid(cfg)
