"""Safety: the priority-based safety supervisor (paper §IV, DECISIONS.md §4) and its benchmark."""

from repro.safety.supervisor import SupervisorReport, decide, draw_noise, supervise

__all__ = ["SupervisorReport", "decide", "draw_noise", "supervise"]
