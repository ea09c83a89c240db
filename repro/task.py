"""What a run is trained and tested on, as one value: :class:`Task` (torch-free, no numba).

A run's config (``repro.algos.config``) carries these fields flat -- they are its CLI options and part of its
hashed identity (``repro.runs.run_id``) -- and derives its :attr:`~repro.algos.config.RunConfig.task` from them;
:func:`repro.envs.make_env` builds the env of a task, and nothing else builds a run's env.  The rules of the
fields (their choices, the horizon's bounds, when a supervisor acts) are written here once.

    >>> from repro.task import Task
    >>> Task(mode="hard", tn=8).describe()
    'hard, T_n=8'
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

from repro.scenario import LANE_COUNTS, MODES, SUPERVISOR_MODES, TN_MAX

REWARDS = ("local", "global")  # the training reward: regional (the paper's) or the mean over CAVs
BACKENDS = ("fast", "highway")  # the simulator: numba arrays, or highway-env 1.12.1 (the reference)


@dataclass(frozen=True)
class Task:
    """The scenario a run trains and tests on, and the safety supervisor acting in it.  Bad values raise
    ``ValueError`` with a one-line message naming the field; numbers given as strings are coerced."""

    mode: str = "hard"
    """Traffic density: easy, medium or hard."""
    lanes: int = 1
    """Through lanes: 1 (the paper's main scenario) or 2 (paper §V-G)."""
    reward: str = "local"
    """Training reward: local (regional, the paper's) or global (mean over CAVs)."""
    w_c: float = 200.0
    """Collision penalty weight w_c of the reward."""
    w_l: float | None = None
    """Lane-change cost weight w_l of the reward; None = the scenario's (0 with 1 through lane, 2 with 2)."""
    backend: str = "fast"
    """Simulator backend: fast (numba) or highway (highway-env reference)."""
    tn: int | None = None
    """Safety-supervisor horizon T_n in policy steps (None = no supervisor)."""
    supervisor_mode: str = "paper"
    """Safety-supervisor variant (with tn): paper (Algorithm 1, DECISIONS.md §4) or legacy (the authors' code)."""

    def __post_init__(self):
        set_ = object.__setattr__  # frozen: the coerced values are set once, here
        set_(self, "lanes", as_int("lanes", self.lanes))
        set_(self, "w_c", as_float("w_c", self.w_c))
        if self.w_l is not None:
            set_(self, "w_l", as_float("w_l", self.w_l))
        if self.tn is not None:
            set_(self, "tn", as_int("tn", self.tn))
        check(self.mode in MODES, f"unknown mode {self.mode!r}; choose one of {', '.join(MODES)}")
        check(self.reward in REWARDS, f"unknown reward {self.reward!r}; choose 'local' or 'global'")
        check(self.backend in BACKENDS, f"unknown backend {self.backend!r}; choose 'fast' or 'highway'")
        check(self.lanes in LANE_COUNTS,
              f"lanes must be {' or '.join(map(str, LANE_COUNTS))} (through lanes), got {self.lanes}")
        check(self.tn is None or 1 <= self.tn <= TN_MAX,
              f"tn (supervisor horizon) must be 1 to {TN_MAX} policy steps, got {self.tn}")
        check(self.supervisor_mode in SUPERVISOR_MODES,
              f"unknown supervisor_mode {self.supervisor_mode!r}; choose 'paper' or 'legacy'")
        check(self.w_l is None or self.w_l >= 0, f"w_l must be >= 0, got {self.w_l}")

    @property
    def supervised(self) -> bool:
        """Does the safety supervisor act?  It does exactly when a horizon is set; without one the proposed
        action is the executed one and no supervisor mode applies (so a run's id hashes neither)."""
        return self.tn is not None

    def replace(self, **changes) -> Task:
        """This task with ``changes`` (validated again), e.g. a policy tested under another horizon."""
        return dataclasses.replace(self, **changes)

    def describe(self) -> str:
        """A short label: the mode, then what differs from the paper's main scenario, e.g. ``hard, T_n=8``,
        ``medium, global reward, 2 lanes``, ``hard, T_n=8 (legacy)``."""
        parts = [self.mode]
        if self.reward != "local":
            parts.append(f"{self.reward} reward")
        if self.w_c != 200.0:
            parts.append(f"w_c={self.w_c:g}")
        if self.lanes != 1:
            parts.append(f"{self.lanes} lanes")
        if self.w_l is not None:
            parts.append(f"w_l={self.w_l:g}")
        if self.supervised:
            parts.append(f"T_n={self.tn}" + (f" ({self.supervisor_mode})" if self.supervisor_mode != "paper" else ""))
        if self.backend != "fast":
            parts.append(f"{self.backend} backend")
        return ", ".join(parts)


FIELDS = tuple(f.name for f in dataclasses.fields(Task))


def task_of(obj) -> Task:
    """The task of any object with (some of) the task's fields as attributes, e.g. a run config: a field it
    lacks takes the task's default (a benchmark's config has no ``lanes``: one through lane)."""
    has = _field_names(obj)
    return Task(**{name: getattr(obj, name) for name in FIELDS if name in has})


def _field_names(obj) -> frozenset[str]:
    if dataclasses.is_dataclass(obj):
        return frozenset(f.name for f in dataclasses.fields(obj))
    return frozenset(vars(obj))


# --- coercion shared with the configs (repro.algos.config) -------------------------------------------------
def check(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


def as_int(name, value) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral | float | str):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    try:
        out = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if isinstance(value, float) and out != value:
        raise ValueError(f"{name} must be an integer, got {value!r}")
    return out


def as_float(name, value) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return out
