"""What both supervisor modes share around their kernels: the supervisor object an env is given (the
:class:`repro.sim.env.Supervisor` interface) with its scratch arrays, and the info dict of one call."""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from repro.scenario import MAX_CAV_ALL, TN_MAX


class KernelSupervisor(ABC):
    """A supervisor of horizon ``tn`` policy steps whose decision is one compiled kernel call on the env's
    :meth:`~repro.sim.env.MergeEnv.traffic_state`, with the random draws taken beforehand from ``env.rng``.

    A mode provides ``mode``, ``workspace_cls`` (its kernel's scratch and outputs), ``draw`` (its random
    draws for one call: ``draw(rng, n_cav, n, n_max)``, in its documented order and count), :meth:`_run` and
    :meth:`_report`.  The workspace is kept here between calls, reallocated when a scene outgrows it; it is
    sized for the largest scenario and T_n <= TN_MAX at least, so one compilation serves every call."""

    mode: str
    workspace_cls: type
    draw: Callable[..., tuple]

    def __init__(self, tn: int):
        import repro  # not at module level: the numba cache key follows module-level imports only

        repro.note_numba_compile()
        if not 1 <= int(tn) <= TN_MAX:
            raise ValueError(f"supervisor horizon T_n must be 1 to {TN_MAX} policy steps, got {tn}")
        self.tn = int(tn)
        self._workspace = None

    def __repr__(self) -> str:
        return f"{type(self).__name__}(tn={self.tn})"

    def workspace(self, state):
        """The workspace for ``state`` (this one's, or a larger one when the scene outgrows it)."""
        ws = self._workspace
        n_max = state.f.shape[1]
        if ws is None or not ws.fits(n_max, state.n_cav, self.tn):
            ws = self._workspace = self.workspace_cls(n_max, max(state.n_cav, MAX_CAV_ALL), max(self.tn, TN_MAX))
        return ws

    def step(self, env, proposed: np.ndarray) -> tuple[np.ndarray, float]:
        """The supervisor on an env's step, without a report or an info dict: (executed actions int64
        (n_cav,), decision time in ms: the random draws and the compiled decision).  ``proposed``: int64
        (n_cav,)."""
        state = env.traffic_state()
        ws = self.workspace(state)
        t0 = time.perf_counter()
        draws = self.draw(env.rng, state.n_cav, state.n, state.f.shape[1])
        executed = self._run(state, proposed, env.last_executed, draws, ws)
        return executed, (time.perf_counter() - t0) * 1e3

    def supervise(self, env, actions, report: bool = False):
        """The decision :meth:`step` takes on the env's current state (same draws from ``env.rng``), with its
        info: (executed actions int64 (n_cav,), {"proposed_actions", "executed_actions", "interventions" (bool
        per CAV), "supervisor_ms"}, + "supervisor_report" when ``report``: everything the call predicted)."""
        proposed = np.ascontiguousarray(actions, np.int64).reshape(-1)
        rep = None
        if report:
            state = env.traffic_state()
            ws = self.workspace(state)
            t0 = time.perf_counter()
            draws = self.draw(env.rng, state.n_cav, state.n, state.f.shape[1])
            executed, rep = self._report(state, proposed, env.last_executed, draws, ws)
            ms = (time.perf_counter() - t0) * 1e3
        else:
            executed, ms = self.step(env, proposed)
        return executed, call_info(proposed, executed, ms, rep)

    # --- what a mode provides ---------------------------------------------------------------------------
    @abstractmethod
    def _run(self, state, proposed, last_executed, draws, ws) -> np.ndarray:
        """The kernel's decision: the executed actions (a fresh int64 (n_cav,) array)."""

    @abstractmethod
    def _report(self, state, proposed, last_executed, draws, ws) -> tuple:
        """(executed actions, the mode's report) of the same decision."""


def call_info(proposed, executed, ms: float, report=None) -> dict:
    """The info of one supervisor call: proposed / executed actions, which CAVs were replaced, the decision
    time in ms, and the report when one was asked for."""
    info = {"proposed_actions": proposed.copy(), "executed_actions": executed.copy(),
            "interventions": executed != proposed, "supervisor_ms": ms}
    if report is not None:
        info["supervisor_report"] = report
    return info
