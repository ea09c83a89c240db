"""Which exceptions are the user's input problems (one-line message, exit code 2 in the CLI).

Set ``REPRO_DEBUG=1`` to see the full traceback instead.
"""

from __future__ import annotations

import os

from repro.experiments.errors import ReproUsageError

USER_ERRORS: tuple[type[BaseException], ...] = (
    () if os.environ.get("REPRO_DEBUG") else (ReproUsageError, ValueError, FileNotFoundError)
)
