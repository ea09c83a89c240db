"""Priority-based safety supervisor: the paper's Algorithm 1 (DECISIONS.md §4), predicted with the
simulator's own dynamics.

At every policy step, before the CAVs' proposed meta-actions are executed:

1. every CAV gets a priority p = p_m + p_d + p_h + sigma (paper Eq. 10, alpha = 1): p_m = 0.5 and
   p_d = (x - 320) / 100 on the merge section (lane b-c-1), p_h = -log(headway / (1.2 v)) with the shared
   headway rule (0 when v <= 0), sigma ~ Normal(0, 0.001) (0.001 = standard deviation);
2. in descending priority, each CAV (the "ego") is checked: the state is copied and the real dynamics
   (:func:`repro.sim.dynamics.substep`) are run for 3 T_n sub-steps, the HDVs with their acceleration and
   steering commands multiplied by factors drawn once per HDV per call from U[0.95, 1.05]; every CAV's
   meta-action is applied once at the start (the motion primitive), IDLE at the later policy steps.
   Already-checked CAVs use their decided action, not-yet-checked ones the action they executed at the
   previous policy step, the ego its proposal;
3. conflict = the ego becomes crashed (the shared collision rule, against any vehicle or the obstacle) at
   any predicted sub-step.  Then every mask-valid action is predicted the same way and ranked: the latest
   predicted crash first (never = best), then the largest min-over-horizon safety margin (Eq. 11), ties
   to the proposal, then IDLE, SLOWER, FASTER, LANE_LEFT, LANE_RIGHT.

The whole decision is one numba call (:func:`repro.safety.kernel.decide_kernel`) on the state arrays; the
random draws are made beforehand in Python from the environment's generator (:func:`draw_noise`), in a fixed
order: sigma for each CAV in index order, then [acceleration, steering] factors per HDV in index order.

The fast path takes the same decisions as predicting every candidate in full (tests/safety pin this) with exact
shortcuts: an ego that no vehicle (nor the obstacle) can reach within the horizon -- a bound from the speed limits
of the dynamics, :func:`repro.safety.kernel.reach_bounds` -- keeps its proposal without a prediction (so does an
ego already crashed, which cannot conflict); a prediction whose joint CAV actions give the state the last complete
one had after its meta-actions (equal actions, or another action with the same effect, e.g. FASTER at the top
speed level for IDLE: :func:`repro.safety.prediction._same_meta_action`) is not re-run; a prediction is computed
incrementally from the last complete one, re-simulating only the vehicles its changed actions can reach
(:func:`repro.safety.prediction.rollout`); a proposal's safety margin is computed (from the taped prediction)
only when it conflicts; a candidate's prediction stops as soon as it can no longer beat the best candidate so
far.  None of them draws or skips a random number: the draws are made before the decision, whatever it finds.
``decide(..., report=True)`` predicts everything in full and returns a :class:`SupervisorReport`.
docs/supervisor.md gives every choice and how it differs from the authors' code.

Three files: :mod:`repro.safety.prediction` (a prediction, incremental from the last one),
:mod:`repro.safety.kernel` (priorities, reach bound, ranking: the numba decision), and here the Python side
(the random draws, the workspace, :func:`decide` and its report, the supervisor object the env is given).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from repro.safety.calls import KernelSupervisor
from repro.safety.kernel import (  # noqa: F401  (re-exported too: R_BOUND, R_ROLLOUTS, TIE_ORDER, priority_terms, ...)
    C_STATE,
    C_STEP,
    EVALUATED,
    F_PD,
    F_PH,
    F_PM,
    F_PRIO,
    IW_ROWS,
    NFO,
    NI,
    NOISE,
    R_BOUND,
    R_CONFLICT,
    R_EXEC,
    R_ORDER,
    R_ROLLOUTS,
    SIGMA_STD,
    TIE_ORDER,
    W_BASEACTS,
    W_CAVSTEP,
    W_DLIST,
    W_IND,
    W_JOIN,
    decide_kernel,
    priority_terms,
    reach_bounds,
)
from repro.safety.prediction import MARGIN_CAP, _rebase, rollout, safety_margin  # noqa: F401  (MARGIN_CAP, _rebase)
from repro.scenario import SUBSTEPS, TN_MAX
from repro.sim import dynamics as dyn
from repro.sim import rules


# --- Python side -------------------------------------------------------------------------------------
def draw_noise(rng: np.random.Generator, n_cav: int, n: int, n_max: int | None = None):
    """The supervisor's random draws for one call, in the documented order: sigma ~ Normal(0, 0.001) for
    each CAV in index order, then U[0.95, 1.05] factors [acceleration, steering] per HDV in index order.
    Returns (sigma (n_cav,), gain (2, n_max)) with gain = 1 for the CAVs and unused slots."""
    sigma = rng.normal(0.0, SIGMA_STD, n_cav)
    u = rng.uniform(1.0 - NOISE, 1.0 + NOISE, (n - n_cav, 2))
    gain = np.ones((2, n if n_max is None else n_max))
    gain[:, n_cav:n] = u.T
    return sigma, gain


class Workspace:
    """Preallocated scratch and output arrays of :func:`decide_kernel` for states of up to ``n_max``
    vehicles, ``cav_max`` CAVs and horizons up to ``tn_max`` policy steps."""

    def __init__(self, n_max: int, cav_max: int, tn_max: int = TN_MAX):
        self.n_max, self.cav_max, self.tn_max = n_max, cav_max, tn_max
        c = max(cav_max, 1)
        phases = 4 * SUBSTEPS * tn_max
        self.fs = np.zeros((dyn.NF, n_max))
        self.ks = np.zeros((dyn.NK, n_max), np.int64)
        self.tf = np.zeros((2, phases, dyn.NF, n_max))
        self.tk = np.zeros((2, phases, dyn.NK, n_max), np.int64)
        self.iw = np.zeros((IW_ROWS, max(n_max, c)), np.int64)
        self.mask = np.zeros(rules.N_ACTIONS, np.bool_)
        self.out_i = np.zeros((NI, c), np.int64)
        self.out_f = np.zeros((NFO, max(n_max, c)))
        self.cand_i = np.zeros((c, rules.N_ACTIONS, 2), np.int64)
        self.cand_f = np.zeros((c, rules.N_ACTIONS))
        self.joint = np.zeros((c, c), np.int64)
        self.no_traj = np.zeros((1, 1, 1, 1, 2))

    def fits(self, n_max: int, n_cav: int, tn: int) -> bool:
        return self.n_max >= n_max and self.cav_max >= n_cav and self.tn_max >= tn


def run_kernel(state, proposed, last_executed, tn: int, sigma, gain, ws: Workspace, full: bool = False,
               traj=None) -> int:
    """Call :func:`decide_kernel` on a :class:`~repro.sim.state.TrafficState` with a workspace (no checks,
    no allocation beyond numba's: the fast path and the benchmark's timed call)."""
    n, n_cav = state.n, state.n_cav
    # whole workspace arrays (the kernel uses the first n / n_cav entries): one layout, one compilation
    return decide_kernel(state.f, state.k, n, n_cav, proposed, last_executed, sigma, gain, SUBSTEPS * int(tn), full,
                         ws.fs, ws.ks, ws.tf, ws.tk, ws.iw, ws.mask, ws.out_i, ws.out_f, ws.cand_i, ws.cand_f,
                         ws.joint, ws.no_traj if traj is None else traj)


@dataclass
class SupervisorReport:
    """Everything one supervisor call decided and predicted (for notebooks and the paper's Fig. 5).

    Arrays are per CAV in index order unless said otherwise; sub-steps count from 1 (sub-step s is at
    s / 15 s); candidate arrays are indexed by action (LANE_LEFT, IDLE, LANE_RIGHT, FASTER, SLOWER).
    """

    tn: int
    proposed: np.ndarray
    last_executed: np.ndarray
    executed: np.ndarray
    order: list[int]  # CAV indices, highest priority first
    priority: np.ndarray  # p = p_m + p_d + p_h + sigma
    p_m: np.ndarray
    p_d: np.ndarray
    p_h: np.ndarray
    sigma: np.ndarray
    gain: np.ndarray  # (2, n): [acceleration, steering] factors (1 for the CAVs)
    conflict: list[int | None]  # predicted crash sub-step of the proposal, None = safe
    valid: np.ndarray  # (n_cav, 5) the action mask on the current state
    margins: np.ndarray  # (n_cav, 5) min-over-horizon safety margin (NaN = not a candidate)
    candidate_conflict: np.ndarray  # (n_cav, 5) predicted crash sub-step, -1 = none, -2 = not predicted
    joint: np.ndarray  # (n_cav, n_cav) the CAV actions assumed while checking each CAV (row = ego)
    trajectories: np.ndarray  # (n_cav, 5, 3 tn + 1, n, 2) predicted x, y of every vehicle (NaN = none)
    ms: float = 0.0
    notes: dict = field(default_factory=dict)

    @property
    def interventions(self) -> np.ndarray:
        return self.executed != self.proposed

    @property
    def candidate_collides(self) -> np.ndarray:
        """(n_cav, 5) bool: the candidate's prediction has the CAV crash (False where not predicted)."""
        return self.candidate_conflict > 0

    def trajectory(self, cav: int, action: int | None = None) -> np.ndarray:
        """(3 tn + 1, n, 2) predicted x, y of every vehicle when checking ``cav`` with ``action``
        (default: its proposal); row 0 is the current state."""
        return self.trajectories[cav, self.proposed[cav] if action is None else action]

    def executed_trajectory(self, cav: int) -> np.ndarray:
        return self.trajectories[cav, self.executed[cav]]


def decide(state, proposed, last_executed, tn: int, sigma, gain, report: bool = False,
           workspace: Workspace | None = None):
    """The supervisor's decision on a state (``TrafficState``-like: ``f``, ``k``, ``n``, ``n_cav``) given
    the random draws (:func:`draw_noise`).  Returns (executed actions int64 (n_cav,), SupervisorReport or
    None).  With ``report=True`` every mask-valid action of every CAV is predicted over the whole horizon
    and the trajectories are kept; the decisions are the same as without."""
    n, n_cav = int(state.n), int(state.n_cav)
    if tn < 1:
        raise ValueError(f"supervisor horizon T_n must be >= 1 policy step, got {tn}")
    proposed = np.ascontiguousarray(proposed, np.int64).reshape(-1)
    last_executed = np.ascontiguousarray(last_executed, np.int64).reshape(-1)
    if proposed.shape[0] != n_cav or last_executed.shape[0] != n_cav:
        raise ValueError(f"expected {n_cav} proposed and last-executed actions, got {proposed.shape[0]} and "
                         f"{last_executed.shape[0]}")
    sigma = np.ascontiguousarray(sigma, np.float64)
    gain = np.ascontiguousarray(gain, np.float64)
    n_max = state.f.shape[1]
    ws = workspace if workspace is not None and workspace.fits(n_max, n_cav, tn) else \
        Workspace(n_max, n_cav, max(tn, TN_MAX))
    traj = None
    if report:
        traj = np.full((n_cav, rules.N_ACTIONS, SUBSTEPS * tn + 1, n_max, 2), np.nan)
    t0 = time.perf_counter()
    run_kernel(state, proposed, last_executed, tn, sigma, gain, ws, full=report, traj=traj)
    ms = (time.perf_counter() - t0) * 1e3
    executed = ws.out_i[R_EXEC, :n_cav].copy()
    if not report:
        return executed, None
    out_i, out_f = ws.out_i[:, :n_cav], ws.out_f[:, :n_cav]
    cand_i = ws.cand_i[:n_cav]
    evaluated = cand_i[..., C_STATE] == EVALUATED
    valid = np.zeros((n_cav, rules.N_ACTIONS), bool)
    m = np.zeros(rules.N_ACTIONS, np.bool_)
    for i in range(n_cav):
        rules.action_mask_row(state.f[dyn.X, i], state.f[dyn.Y, i], state.k[dyn.LANE, i],
                              state.k[dyn.SIDX, i], m)
        valid[i] = m
    rep = SupervisorReport(
        tn=int(tn), proposed=proposed.copy(), last_executed=last_executed.copy(), executed=executed,
        order=[int(i) for i in out_i[R_ORDER]], priority=out_f[F_PRIO].copy(), p_m=out_f[F_PM].copy(),
        p_d=out_f[F_PD].copy(), p_h=out_f[F_PH].copy(), sigma=sigma[:n_cav].copy(), gain=gain[:, :n].copy(),
        conflict=[None if s < 0 else int(s) for s in out_i[R_CONFLICT]], valid=valid,
        margins=np.where(evaluated, ws.cand_f[:n_cav], np.nan),
        candidate_conflict=np.where(evaluated, cand_i[..., C_STEP], -2),
        joint=ws.joint[:n_cav, :n_cav].copy(), trajectories=traj[:, :, :, :n, :], ms=ms)
    return executed, rep


@dataclass
class MarginTrace:
    """One prediction of the ego's candidate as the supervisor runs it (:func:`rollout`, report mode) and its
    safety margin (Eq. 11, :func:`safety_margin`) at every predicted sub-step (for the paper's Fig. 6)."""

    action: int
    crash_substep: int  # the ego's predicted crash sub-step, -1 = none
    margin: float  # rollout's min-over-horizon margin (sub-steps 1..crash or 1..3 T_n): the candidate's score
    margins: np.ndarray  # (3 T_n,) the margin at sub-steps 1..3 T_n
    trajectory: np.ndarray  # (3 T_n + 1, n, 2) predicted x, y of every vehicle, row 0 = now
    lanes: np.ndarray  # (3 T_n + 1, n) predicted lane codes, row 0 = now


def margin_trace(state, actions, gain, tn: int, ego: int) -> MarginTrace:
    """The supervisor's prediction of the joint CAV ``actions`` (``actions[ego]`` = the candidate; the others as
    the supervisor assumes them while checking the ego: ``SupervisorReport.joint[ego]``) over ``tn`` policy
    steps with the HDV ``gain`` draws: one non-incremental :func:`rollout` call, as ``decide(report=True)``
    predicts each candidate, then :func:`safety_margin` on each taped post-collision state.  ``margin``
    equals the report's ``margins[ego, action]``."""
    n, n_cav, nsub = int(state.n), int(state.n_cav), SUBSTEPS * int(tn)
    acts = np.ascontiguousarray(actions, np.int64).reshape(-1).copy()
    ws = Workspace(state.f.shape[1], n_cav, max(int(tn), TN_MAX))
    traj = np.full((nsub + 1, state.f.shape[1], 2), np.nan)
    iw = ws.iw
    step, margin, _, _ = rollout(state.f, state.k, n, n_cav, acts, np.ascontiguousarray(gain, np.float64), nsub, ego,
                                 ws.fs, ws.ks, ws.tf, ws.tk, 0, 1, False, iw[W_BASEACTS], iw[W_IND], iw[W_JOIN],
                                 iw[W_DLIST], False, -2, 0.0, traj, iw[W_CAVSTEP], True)
    lane_change = acts[ego] in (rules.LANE_LEFT, rules.LANE_RIGHT)
    after = [4 * s + 3 for s in range(nsub)]  # the post-collision phase of each sub-step, as rollout scores it
    margins = np.array([safety_margin(ws.tf[1, p], ws.tk[1, p], n, ego, lane_change) for p in after])
    lanes = np.vstack([state.k[dyn.LANE, :n], ws.tk[1, after, dyn.LANE, :n]])
    return MarginTrace(int(acts[ego]), int(step), float(margin), margins, traj[:, :n].copy(), lanes)


class PaperSupervisor(KernelSupervisor):
    """The paper's supervisor (Algorithm 1, DECISIONS.md §4) of horizon ``tn`` as the env calls it
    (:class:`repro.sim.env.Supervisor`): the env's traffic state, the random draws from ``env.rng``
    (:func:`draw_noise`), the previous actions ``env.last_executed``; reports are :class:`SupervisorReport`."""

    mode, workspace_cls, draw = "paper", Workspace, staticmethod(draw_noise)

    def _run(self, state, proposed, last_executed, draws, ws):
        run_kernel(state, proposed, np.ascontiguousarray(last_executed, np.int64), self.tn, *draws, ws)
        return ws.out_i[R_EXEC, :state.n_cav].copy()

    def _report(self, state, proposed, last_executed, draws, ws):
        return decide(state, proposed, last_executed, self.tn, *draws, report=True, workspace=ws)
