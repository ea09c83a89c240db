"""Which exceptions are the user's input problems (one-line message, exit code 2 in the CLI).

Set ``REPRO_DEBUG=1`` to see the full traceback instead.
"""

from __future__ import annotations

import os
from pathlib import Path


class ReproUsageError(Exception):
    """Something the user can fix with another command or another input (the CLI maps it to exit code 2)."""

    exit_code = 2


class DamagedFileError(ReproUsageError):
    """A file of a run directory (or the cache) cannot be read; the message names it and the fix."""

    def __init__(self, path, problem: str, fix: str, state: str = "unreadable"):
        self.path, self.problem, self.fix = Path(path), problem, fix
        super().__init__(f"{self.path} is {state} ({problem}): {fix}")


class UnwritableError(ReproUsageError):
    """An output file cannot be written (read-only, no permission, no space); the message names it."""

    def __init__(self, path, error: OSError):
        self.path = Path(path)
        super().__init__(f"cannot write {self.path}: {error.strerror or first_line(error)} (make {self.path.parent} "
                         "writable or write elsewhere)")


def first_line(exc: BaseException, limit: int = 120) -> str:
    """An exception's message as one short line (its type name when it has none)."""
    lines = str(exc).strip().splitlines()
    text = lines[0] if lines else type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


USER_ERRORS: tuple[type[BaseException], ...] = (
    () if os.environ.get("REPRO_DEBUG") else (ReproUsageError, ValueError, FileNotFoundError)
)
