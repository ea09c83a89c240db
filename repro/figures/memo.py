"""Memos of the drawn figures' frames in the user's cache, so that a fresh ``repro figure N`` need not start torch
(Fig. 4's network) or numba and a replay (Fig. 1, 5, 6's scenes), most of its 3 s.

A drawn figure's frame is a function of the package's code, the libraries it runs on and the run files it reads,
nothing else.  Its memo, ``$XDG_CACHE_HOME/repro-figures/<kind>-<key>.json`` (beside numba's compiled kernels),
is keyed by a digest of every source file of the package, the versions of Python and of the numeric libraries
(read from their metadata: nothing is imported) and the names and bytes of the input files: an edited source
file, another library version or a changed run file is another key.  A miss computes the rows and writes the memo
atomically (an unwritable cache is only slower); a memo that does not parse, holds another key or does not match
its own sha256 (a damaged file) is computed again, never trusted.  The rows go through JSON (NumPy scalars as
their Python values), so a hit gives the frame the computation gives: the tests compare both, CSV and drawing.

Only a fresh process reads memos (:func:`fresh`): one that has imported the modules computing a frame (a test
patching them, a notebook) computes it from the code as it is then.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

LIBRARIES = ("torch", "numba", "numpy", "pandas", "scipy")


def fresh(*modules: str) -> bool:
    """True when none of ``modules`` is imported yet: the frame they compute can come from its memo."""
    return not any(m in sys.modules for m in modules)


def key(*parts: str, files: Iterable[Path] = (), root: Path | None = None) -> str:
    """The memo key of a frame computed by the package (``root``: its directory) from the input ``files``,
    with ``parts`` (what else selects the frame: its kind, the run's name)."""
    from importlib.metadata import PackageNotFoundError, version

    import repro

    root = Path(root) if root is not None else Path(repro.__file__).resolve().parent
    digest = hashlib.sha256(repro.source_digest(root, sorted(root.rglob("*.py"))).encode())
    for name in LIBRARIES:
        try:
            digest.update(f"{name} {version(name)}\n".encode())
        except PackageNotFoundError:
            digest.update(f"{name} none\n".encode())
    digest.update(f"python {sys.version}\n".encode())
    for part in parts:
        digest.update(f"{part}\n".encode())
    for file in files:
        file = Path(file)
        digest.update(f"{file.name} {file.stat().st_size}\n".encode())
        digest.update(hashlib.sha256(file.read_bytes()).digest())
    return digest.hexdigest()[:16]


def path(kind: str, memo_key: str) -> Path:
    import repro

    return repro.user_cache("figures") / f"{kind}-{memo_key}.json"


def _plain(value):
    """A NumPy scalar as its Python value (JSON's types)."""
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not a frame value")


def _digest(rows: list[dict]) -> str:
    return hashlib.sha256(json.dumps(rows, sort_keys=True, default=_plain).encode()).hexdigest()


def read(memo_path: Path, memo_key: str) -> list[dict] | None:
    """The memo's rows, or None when it is missing, unreadable, of another key or does not match its digest."""
    try:
        memo = json.loads(memo_path.read_text())
        rows = memo["rows"]
        if memo["key"] == memo_key and memo["sha256"] == _digest(rows):
            return rows
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return None


def rows(kind: str, memo_key: str, compute: Callable[[], list[dict]]) -> list[dict]:
    """The rows of the memo ``kind``-``memo_key``; a miss (or a damaged memo) computes them and writes the memo."""
    from repro import runs
    from repro.errors import UnwritableError

    memo_path = path(kind, memo_key)
    found = read(memo_path, memo_key)
    if found is not None:
        return found
    computed = json.loads(json.dumps(compute(), default=_plain))  # what a hit will read back
    try:
        runs.atomic_write_text(memo_path, json.dumps({"key": memo_key, "sha256": _digest(computed),
                                                      "rows": computed}))
    except UnwritableError:
        pass
    return computed
