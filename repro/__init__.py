"""repro: reproduction suite for Chen et al., "Deep Multi-agent Reinforcement Learning for Highway
On-Ramp Merging in Mixed Traffic" (IEEE T-ITS 2023)."""

__version__ = "0.1.0"


def numba_sources(root) -> list:
    """The package files compiled code can depend on: every module importing numba at module level, and the
    package modules those import at module level, transitively (a jitted function sees only module globals;
    function-local imports cannot reach it)."""
    import re
    from pathlib import Path

    # the package's module-level imports (column 0, as numba code sees them)
    module_import = re.compile(r"^(?:from (repro(?:\.\w+)*) import (?:\(([^)]*)\)|([^\n]*))|import (repro(?:\.\w+)*))",
                               re.M)
    root = Path(root)

    def module_file(dotted: str):
        base = root.parent.joinpath(*dotted.split("."))
        for path in (base.with_suffix(".py"), base / "__init__.py"):
            if path.is_file():
                return path
        return None

    texts = {path: path.read_text() for path in sorted(root.rglob("*.py"))}
    todo = [p for p, t in texts.items() if re.search(r"^(?:from numba|import numba)\b", t, re.M)]
    seen = set(todo)
    while todo:
        for m in module_import.finditer(texts[todo.pop()]):
            module = m.group(1) or m.group(4)
            names = [n.split("#")[0].split(" as ")[0].strip()
                     for n in (m.group(2) or m.group(3) or "").replace("\n", ",").split(",")]
            for dotted in [module] + [f"{module}.{n}" for n in names if n]:
                path = module_file(dotted)
                if path is not None and path not in seen:
                    seen.add(path)
                    todo.append(path)
    return sorted(seen)


def user_cache(name: str):
    """``repro-<name>`` in the user's cache directory ($XDG_CACHE_HOME, else ~/.cache): compiled kernels, memos."""
    import os
    from pathlib import Path

    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / f"repro-{name}"


def source_digest(root, paths) -> str:
    """sha256 (hex) of the package files ``paths`` under ``root``: their names and bytes, in the given order."""
    import hashlib
    from pathlib import Path

    root = Path(root)
    digest = hashlib.sha256()
    for path in paths:
        digest.update(Path(path).relative_to(root).as_posix().encode())
        digest.update(Path(path).read_bytes())
    return digest.hexdigest()


def _numba_cache_dir() -> None:
    """Key numba's on-disk cache by the source compiled code depends on.

    numba's ``cache=True`` only checks the file of the cached function itself, not the functions it calls,
    so a kernel compiled against an older ``rules`` or ``dynamics`` would silently survive an edit. A cache
    directory named after a hash of those files (:func:`numba_sources`) makes such an edit a fresh compile,
    while an edit elsewhere (the CLI, the figures) keeps the compiled kernels.
    """
    import os
    from pathlib import Path

    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    root = Path(__file__).resolve().parent
    os.environ["NUMBA_CACHE_DIR"] = str(user_cache("numba") / source_digest(root, numba_sources(root))[:16])


# Wall time of the first compile of the simulator's and the supervisor's kernels into an empty cache (repro
# figure 5 on a fresh clone, 2-core machine under load: see note_numba_compile).
COMPILE_SECONDS = 100


def note_numba_compile() -> None:
    """Say on stderr, once per process tree and only to a terminal, that the compiled kernels are not cached
    yet for this code (a fresh clone, an edited kernel): the command compiles them first, once."""
    import os
    import sys
    from pathlib import Path

    cache = os.environ.get("NUMBA_CACHE_DIR")
    if not cache or os.environ.get("REPRO_COMPILE_NOTED"):
        return
    os.environ["REPRO_COMPILE_NOTED"] = "1"  # inherited by worker processes: one line per command
    if sys.stderr.isatty() and not any(Path(cache).rglob("*.nbi")):
        sys.stderr.write(f"compiling the simulator (numba, once for this version of the code: about "
                         f"{COMPILE_SECONDS} s; cached in {cache})\n")


_numba_cache_dir()
