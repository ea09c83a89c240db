"""What both supervisor modes share around their kernels: the scratch arrays kept on the environment between
calls, and the info dict of one call."""

from __future__ import annotations

from repro.scenario import MAX_CAV_ALL


def env_workspace(env, state, tn: int, workspace_cls):
    """The env's workspace of ``workspace_cls`` (kept in ``env._supervisor``), reallocated when the scene
    outgrows it or the env changed supervisor mode; sized for the largest scenario and T_n <= 14 at least, so
    one compilation serves every call."""
    ws = getattr(env, "_supervisor", None)
    n_max = state.f.shape[1]
    if not isinstance(ws, workspace_cls) or not ws.fits(n_max, state.n_cav, tn):
        ws = workspace_cls(n_max, max(state.n_cav, MAX_CAV_ALL), max(tn, 14))
        env._supervisor = ws
    return ws


def call_info(proposed, executed, ms: float, report=None) -> dict:
    """The info of one supervisor call: proposed / executed actions, which CAVs were replaced, the decision
    time in ms, and the report when one was asked for."""
    info = {"proposed_actions": proposed.copy(), "executed_actions": executed.copy(),
            "interventions": executed != proposed, "supervisor_ms": ms}
    if report is not None:
        info["supervisor_report"] = report
    return info
