"""Safety: the priority-based safety supervisor (paper §IV, DECISIONS.md §4), the authors' supervisor as coded
(:mod:`repro.safety.legacy`, ``supervisor_mode="legacy"``) and their benchmark."""

from repro.safety.supervisor import SupervisorReport, decide, draw_noise, supervise

__all__ = ["SupervisorReport", "decide", "draw_noise", "supervise"]
