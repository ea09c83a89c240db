"""repro: reproduction suite for Chen et al., "Deep Multi-agent Reinforcement Learning for Highway
On-Ramp Merging in Mixed Traffic" (IEEE T-ITS 2023)."""

__version__ = "0.1.0"


def _numba_cache_dir() -> None:
    """Key numba's on-disk cache by the package source.

    numba's ``cache=True`` only checks the file of the cached function itself, not the functions it calls,
    so a kernel compiled against an older ``rules`` or ``dynamics`` would silently survive an edit. A cache
    directory named after a hash of every source file of the package makes any edit a fresh compile.
    """
    import hashlib
    import os
    from pathlib import Path

    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "repro-numba"
    os.environ["NUMBA_CACHE_DIR"] = str(base / digest.hexdigest()[:16])


_numba_cache_dir()
