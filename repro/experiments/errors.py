"""User-facing errors of the experiment layer: each has a one-line message the CLI prints, exit code 2."""

from __future__ import annotations

from repro.errors import ReproUsageError

__all__ = ["MissingRunsError", "NotBuildableError", "ReproUsageError",
           "UnknownArtifactError"]


class UnknownArtifactError(ReproUsageError, KeyError):
    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class NotBuildableError(ReproUsageError):
    """The artifact is declared but cannot be built (its ``reason`` says why)."""


class MissingRunsError(ReproUsageError):
    """A figure or table needs runs that are not in the cache; the message names them and the command."""

    def __init__(self, artifact: str, missing: list[str], total: int, command: str, data_dir):
        self.artifact, self.missing, self.total, self.command = artifact, list(missing), total, command
        more = len(self.missing) - 4
        shown = ", ".join(self.missing[:4]) + (f" (+{more} more)" if more > 0 else "")
        super().__init__(
            f"{artifact}: {len(self.missing)} of {total} runs missing from {data_dir}: {shown}; "
            f"make them with: {command}"
        )
