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


def train_config(spec: RunSpec, data_dir: Path | str = Path("data")):
    """The config of a spec (its algorithm's torch-free config class, repro.algorithms); ``init_from`` = the
    parent's run directory under ``data_dir``."""
    kw = {k: getattr(spec, k) for k in KEY_FIELDS} | dict(spec.extra)
    if spec.parent is not None:
        kw["init_from"] = str(Path(data_dir) / "runs" / run_id(spec.parent))
    return algorithms.get(spec.algo).config_class()(**kw)


@lru_cache(maxsize=8192)
def run_id(spec: RunSpec) -> str:
    """``runs.run_id`` of the spec's config (independent of the data directory)."""
    cfg = train_config(spec)
    from repro.algos.runs import run_id as rid

    return rid(cfg)
