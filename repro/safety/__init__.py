"""Safety: the priority-based safety supervisor (paper §IV, DECISIONS.md §4), the authors' supervisor as coded
(:mod:`repro.safety.legacy`, ``supervisor_mode="legacy"``) and their benchmark.

Both are objects of the env's :class:`repro.sim.env.Supervisor` interface: ``make_supervisor(tn, mode)`` makes
one, ``repro.envs.make_env(..., tn=..., supervisor_mode=...)`` hands it to an env."""

from repro.safety.legacy import LegacySupervisor
from repro.safety.supervisor import PaperSupervisor, SupervisorReport, decide, draw_noise
from repro.scenario import SUPERVISOR_MODES


def make_supervisor(tn: int | None, mode: str = "paper") -> PaperSupervisor | LegacySupervisor | None:
    """The supervisor of horizon ``tn`` policy steps (None: no supervisor) in ``mode`` "paper" (Algorithm 1,
    the default) or "legacy" (the authors' code); ValueError for an unknown mode or ``tn`` < 1."""
    if mode not in SUPERVISOR_MODES:
        raise ValueError(f"unknown supervisor_mode {mode!r}; choose 'paper' or 'legacy'")
    if tn is None:
        return None
    return PaperSupervisor(tn) if mode == "paper" else LegacySupervisor(tn)


__all__ = ["LegacySupervisor", "PaperSupervisor", "SupervisorReport", "decide", "draw_noise", "make_supervisor"]
