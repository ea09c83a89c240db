"""Where the suite's files are: the checkout the package runs from and its run cache.

The data directory (the run cache ``runs/``, ``INDEX.csv``, ``tolerances.toml``) is, first found:

1. the ``--data-dir`` a command was given;
2. ``$REPRO_DATA_DIR``;
3. ``data/`` of the source checkout this package was imported from (an editable install or ``PYTHONPATH``),

so ``repro figure 9`` finds the committed cache from any working directory.  A package installed without its
checkout has no default: a command that needs the cache says so in one line.  Generated files (figures,
tables, the scorecard, training runs and smoke sweeps) go to the checkout too, or to the working directory
when there is none.
"""

from __future__ import annotations

import os
import tomllib
from functools import cache
from pathlib import Path

from repro.errors import ReproUsageError

ENV_DATA_DIR = "REPRO_DATA_DIR"


class NoDataError(ReproUsageError):
    """No run cache where a command looked for one."""


@cache
def checkout() -> Path | None:
    """The source checkout holding this package (the directory above ``repro/`` whose pyproject.toml names
    the project ``repro``), or None for an installed copy."""
    root = Path(__file__).resolve().parent.parent
    try:
        project = tomllib.loads((root / "pyproject.toml").read_text()).get("project", {})
    except (OSError, tomllib.TOMLDecodeError):
        return None
    return root if project.get("name") == "repro" else None


def data_dir(given: Path | str | None = None) -> Path:
    """The run cache: ``given``, else ``$REPRO_DATA_DIR``, else the checkout's ``data/`` (see the module)."""
    if given is not None:
        return Path(given)
    if os.environ.get(ENV_DATA_DIR):
        return Path(os.environ[ENV_DATA_DIR])
    root = checkout()
    if root is None:
        raise NoDataError("no data directory: this repro is not running from a checkout of the suite; "
                          f"pass --data-dir DIR or set {ENV_DATA_DIR}=DIR (a clone's data/)")
    return root / "data"


def cached_data_dir(given: Path | str | None = None) -> Path:
    """:func:`data_dir` for a command that reads the cache: it must exist and hold ``runs/``."""
    d = data_dir(given)
    if not d.is_dir():
        raise NoDataError(f"no data directory {d}: pass --data-dir DIR or set {ENV_DATA_DIR}=DIR (a clone's data/)")
    if not (d / "runs").is_dir():
        raise NoDataError(f"{d} holds no run cache (no runs/ directory): pass --data-dir DIR or set "
                          f"{ENV_DATA_DIR}=DIR (a clone's data/)")
    return d


def local(name: str) -> Path:
    """``name`` in the checkout (``paper_figures``, ``docs/reproduction.md``, ``runs``), else in the working
    directory."""
    root = checkout()
    return Path(name) if root is None else root / name
