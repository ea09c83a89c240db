"""The authors' safety supervisor as coded (reference-code.md §6), quirks included: ``supervisor_mode="legacy"``.

The paper-mode supervisor (:mod:`repro.safety.supervisor`) is Algorithm 1 predicted with the simulator itself
(DECISIONS.md §4).  This module reproduces instead what the authors' public code does, for Table II "as coded"
(docs/supervisor.md, "Legacy mode", lists every quirk with its source).  In short, at every policy step:

1. priority p = 0.5 log(hd / (1.2 v)) (0 when v <= 0), minus 0.5 + (x - 320) / 100 on the merge section, plus
   U(0, 1) * 0.001; the CAVs are checked in ASCENDING p (§6.3);
2. one prediction state E (a copy of the traffic state) is advanced in place by every check, so later checks
   see vehicles already moved to the end of the horizon by earlier ones; each vehicle keeps the trajectory of
   its last propagation.  For each ego (in priority order): if it was already propagated as someone's
   neighbour, it restarts from a fresh copy of the real state; its 4 neighbour slots are computed on E
   (:func:`repro.sim.rules.neighbour_slots`: world x, the fork's lane groups, frozen lane indices); then for
   each of the 3 T_n sub-steps the vehicles [front-left, front-right, ego, rear-left, rear-right] are stepped
   in that order -- except, after the first check, a neighbour that already has a whole trajectory, which is
   reused -- HDVs with an IDM acceleration and a steering toward their current lane computed once at the
   ego's first sub-step (times U[0.95, 1.05] factors) and held, CAVs by ``mdp_step`` (their meta-action
   re-applied at every sub-step: target speed +-5 m/s per sub-step, no clipping, lane index frozen) with the
   current actions (lower-priority CAVs: their proposals);
3. after each sub-step the ego's current state is tested against the 4 neighbours' trajectory points of that
   sub-step and the obstacle (the shared :func:`repro.sim.rules.boxes_collide`).  On a collision each
   mask-valid candidate (order IDLE, LANE_LEFT, LANE_RIGHT, FASTER, SLOWER) is propagated alone from a fresh
   copy for points 0..t and scored by its safety room (§6.6); the first argmax replaces the ego in E and the
   loop goes on from t + 1 -- only the ego's FIRST replacement is committed (later ones change the
   prediction only); the 4 neighbours' crashed flags are reset.

All random numbers come from the environment's generator, drawn in Python before the kernel by
:func:`draw_noise` in a fixed order and count (n_cav + 2 n_cav n_hdv, whatever the prediction finds).  The
decision is one ``@njit`` call (:func:`legacy_kernel`).  Both backends export the same
``env.traffic_state()`` arrays, so they take the same decisions.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from repro.safety.calls import KernelSupervisor
from repro.scenario import SUBSTEPS, TN_MAX
from repro.sim import dynamics as dyn
from repro.sim import road, road_kernels, rules

# --- constants of the coded supervisor (reference-code.md §6) ------------------------------------------
HEADWAY_WEIGHT = 0.5  # the priority's headway term 0.5 log(hd / (1.2 v)) (§6.3; §10 item 14: alpha_3 = 0.5)
MERGE_OFFSET = 0.5  # -0.5 on the merge section (§6.3)
PRIORITY_NOISE = 0.001  # + U(0, 1) * 0.001 (§6.3)
NOISE = 0.05  # HDV steering and acceleration factors U[0.95, 1.05] (§6.4)
DELTA_SPEED = 5.0  # ControlledVehicle.DELTA_SPEED (§2.2): mdp_step's FASTER / SLOWER per sub-step (§6.4)
ROOM_CAP = 100.0  # safety room off the merge section (§6.6)
# Candidate order of the first argmax (§6.3: the mask rule's order, §5.2)
CANDIDATE_ORDER = (rules.IDLE, rules.LANE_LEFT, rules.LANE_RIGHT, rules.FASTER, rules.SLOWER)
_CANDIDATE_ORDER = np.array(CANDIDATE_ORDER, np.int64)
# A trajectory point: the state after a sub-step.
P_X, P_Y, P_H, P_V, P_TSPEED = range(5)
NP = 5
# Rows of the integer / float outputs (n_cav columns).
R_EXEC, R_ORDER, R_NREP = range(3)
NI = 3
F_PRIO, F_HTERM = range(2)
NFO = 2


# --- kernel --------------------------------------------------------------------------------------------
@njit(cache=True)
def headway_term(f, k, n, i):
    """The coded priority's headway term 0.5 log(hd / (1.2 v)) of CAV i (shared headway rule; 0 when v <= 0)."""
    v = f[dyn.V, i]
    if v <= 0:
        return 0.0
    hd = rules.headway_distance(i, f[dyn.X], f[dyn.Y], k[dyn.LANE], n)
    return HEADWAY_WEIGHT * math.log(hd / (rules.HEADWAY_TIME * v))


@njit(cache=True)
def priorities(f, k, n, n_cav, prio_u, prio, hterm, order):
    """The coded priorities of the CAVs on the state (f, k) into ``prio`` (their headway terms into ``hterm``)
    and the check order, ascending p (ties: lower index first), into ``order``."""
    for c in range(n_cav):
        h = headway_term(f, k, n, c)
        p = h
        lane = k[dyn.LANE, c]
        if road.IS_MERGE[lane]:  # -0.5 - (distance travelled on the merge section) / its length
            p += -MERGE_OFFSET - (f[dyn.X, c] - road.LANE_START[lane, 0]) / road.LANE_LENGTH[lane]
        prio[c] = p + prio_u[c] * PRIORITY_NOISE
        hterm[c] = h
    for r in range(n_cav):  # stable insertion sort
        c = r
        b = r
        while b > 0 and prio[order[b - 1]] > prio[c]:
            order[b] = order[b - 1]
            b -= 1
        order[b] = c


@njit(cache=True, inline="always")
def mdp_step(f, k, i, action):
    """The predictor's CAV step (reference-code.md §6.4): follow the road, apply the meta-action AGAIN (FASTER /
    SLOWER: target speed +- 5 m/s, unclipped; a lane change re-targets if reachable), the P controllers, the
    bicycle; the lane index is not updated."""
    x, y = f[dyn.X, i], f[dyn.Y, i]
    if action == rules.FASTER or action == rules.SLOWER:
        k[dyn.TLANE, i] = dyn._followed_lane(k[dyn.TLANE, i], x, y)
        f[dyn.TSPEED, i] += DELTA_SPEED if action == rules.FASTER else -DELTA_SPEED
    else:  # IDLE / LANE_LEFT / LANE_RIGHT: the real meta-action's lane part (follow_road, then the re-target)
        tl, _, _ = dyn._meta_action(action, x, y, f[dyn.V, i], k[dyn.TLANE, i], k[dyn.SIDX, i], f[dyn.TSPEED, i])
        k[dyn.TLANE, i] = tl
    dyn.cav_command(f, i, k[dyn.TLANE, i])
    dyn.bicycle_one(f, k, i, dyn.DT)


@njit(cache=True, inline="always")
def _record(traj, j, p, f, i):
    traj[j, p, P_X] = f[dyn.X, i]
    traj[j, p, P_Y] = f[dyn.Y, i]
    traj[j, p, P_H] = f[dyn.H, i]
    traj[j, p, P_V] = f[dyn.V, i]
    traj[j, p, P_TSPEED] = f[dyn.TSPEED, i]


@njit(cache=True, inline="always")
def _copy_col(src_f, src_k, a, dst_f, dst_k, b):
    for r in range(dyn.NF):
        dst_f[r, b] = src_f[r, a]
    for r in range(dyn.NK):
        dst_k[r, b] = src_k[r, a]


@njit(cache=True)
def safety_room(f0, k0, ego, a, t, fl, rl, fr, rr, own_front, traj, cf, ck, ctraj, end_x):
    """``check_safety_room`` (reference-code.md §6.6): a fresh copy of the real ego (column ``a`` of cf, ck) is
    propagated alone with ``mdp_step(., a)`` for points 0..t (kept in ctraj[a]); at each point the room is
    420 - x on the merge section (lane frozen at its start value) else 100, lowered for a lane change by
    |x_o - x| to each of the 4 neighbours' trajectory points, else by the signed x_f - x to the own-lane
    front; returns the min over the points."""
    _copy_col(f0, k0, ego, cf, ck, a)
    merge = road.IS_MERGE[k0[dyn.LANE, ego]]
    lane_change = a == rules.LANE_LEFT or a == rules.LANE_RIGHT
    m = np.inf
    for tau in range(t + 1):
        mdp_step(cf, ck, a, a)
        _record(ctraj, a, tau, cf, a)
        xc = cf[dyn.X, a]
        room = end_x - xc if merge else ROOM_CAP
        if lane_change:
            for o in (fl, rl, fr, rr):
                if o >= 0:
                    d = abs(traj[o, tau, P_X] - xc)
                    if d < room:
                        room = d
        elif own_front >= 0:
            d = traj[own_front, tau, P_X] - xc
            if d < room:
                room = d
        if room < m:
            m = room
    return m


@njit(cache=True)
def legacy_kernel(f0, k0, n, n_cav, proposed, prio_u, hdv_gain, nsub, fs, ks, traj, tlen, cf, ck, ctraj, mask,
                  out_i, out_f, rep_i, rep_f, slots):
    """The coded supervisor's decision on the state (f0, k0) (see the module doc).  ``prio_u`` (n_cav,) and
    ``hdv_gain`` (n_cav, 2, n_max) are :func:`draw_noise`'s draws; ``nsub`` = 3 T_n.

    Writes: ``out_i[R_EXEC]`` the executed actions, ``[R_ORDER]`` the check order, ``[R_NREP]`` replacements
    per CAV; ``out_f[F_PRIO]``, ``[F_HTERM]``; per CAV and replacement m: ``rep_i[c, m]`` = (point index t,
    chosen action), ``rep_f[c, m]`` = the candidates' rooms (NaN: not a candidate); ``slots[c]`` the 4
    neighbour slots (fl, rl, fr, rr) of its check; ``traj`` / ``tlen`` every vehicle's last trajectory in E
    (points [x, y, heading, speed, target speed] after sub-steps 1..nsub)."""
    acts = out_i[R_EXEC]
    order = out_i[R_ORDER]
    for j in range(n):
        _copy_col(f0, k0, j, fs, ks, j)
        tlen[j] = 0
    for c in range(n_cav):
        acts[c] = proposed[c]
        out_i[R_NREP, c] = 0
    priorities(f0, k0, n, n_cav, prio_u, out_f[F_PRIO], out_f[F_HTERM], order)
    net = dyn.road_of(k0)
    end_x = road_kernels.obstacle_of(net)[0]  # the merge section's end (420)
    for i in range(n_cav):
        c = order[i]
        first_change = True
        if tlen[c] == nsub:  # already propagated as a neighbour: restart from the real state
            _copy_col(f0, k0, c, fs, ks, c)
            tlen[c] = 0
        rules.action_mask_row(fs[dyn.X, c], fs[dyn.Y, c], ks[dyn.LANE, c], ks[dyn.SIDX, c], mask)
        fl, rl, fr, rr = rules.neighbour_slots(c, fs[dyn.X], ks[dyn.LANE], n)
        slots[c, 0], slots[c, 1], slots[c, 2], slots[c, 3] = fl, rl, fr, rr
        # the own-lane front: the front slot of the pair looking at the ego's own lane (main road: left)
        own_front = fl if rules.own_slot_pair(ks[dyn.LANE, c], fs[dyn.X, c]) == 0 else fr
        gain = hdv_gain[i]
        for t in range(nsub):
            for q in range(5):  # the coded stepping order: fl, fr, ego, rl, rr
                v = fl if q == 0 else fr if q == 1 else c if q == 2 else rl if q == 3 else rr
                if v < 0:
                    continue
                if i != 0 and v != c and tlen[v] == nsub:
                    continue  # propagated before: its stored trajectory is reused
                if ks[dyn.CAV, v] == 0:
                    if t == 0:  # HDV command predicted once per ego check, then held
                        dyn.hdv_command(fs, ks, n, v, ks[dyn.LANE, v], gain)
                    if ks[dyn.CRASHED, v] == 0:  # a crashed HDV stays put
                        dyn.bicycle_one(fs, ks, v, dyn.DT)
                else:
                    mdp_step(fs, ks, v, acts[v])
                _record(traj, v, tlen[v], fs, v)
                tlen[v] += 1
            crashed = ks[dyn.CRASHED, c] != 0
            for q in range(4):
                o = fl if q == 0 else rl if q == 1 else fr if q == 2 else rr
                if o >= 0 and rules.boxes_collide(fs[dyn.X, c], fs[dyn.Y, c], fs[dyn.H, c], rules.LENGTH, rules.WIDTH,
                                                  traj[o, t, P_X], traj[o, t, P_Y], traj[o, t, P_H], rules.LENGTH,
                                                  rules.WIDTH):
                    crashed = True
            if rules.hits_obstacle(fs[dyn.X], fs[dyn.Y], fs[dyn.H], c, net):
                crashed = True
            if not crashed:
                continue
            ks[dyn.CRASHED, c] = 1
            # every candidate from a fresh copy over points 0..t; the first argmax in the candidate order
            m = out_i[R_NREP, c]
            best_a, best = -1, -np.inf
            for r in range(rules.N_ACTIONS):
                rep_f[c, m, r] = np.nan
            for r in range(_CANDIDATE_ORDER.shape[0]):
                a = _CANDIDATE_ORDER[r]
                if not mask[a]:
                    continue
                room = safety_room(f0, k0, c, a, t, fl, rl, fr, rr, own_front, traj, cf, ck, ctraj, end_x)
                rep_f[c, m, a] = room
                if best_a < 0 or room > best:
                    best_a, best = a, room
            _copy_col(cf, ck, best_a, fs, ks, c)  # the ego continues as the chosen candidate's copy
            for p in range(t + 1):
                for r in range(NP):
                    traj[c, p, r] = ctraj[best_a, p, r]
            tlen[c] = t + 1
            rep_i[c, m, 0], rep_i[c, m, 1] = t, best_a
            out_i[R_NREP, c] = m + 1
            if first_change:  # only the first replacement is committed
                acts[c] = best_a
                first_change = False
            for q in range(4):
                o = fl if q == 0 else rl if q == 1 else fr if q == 2 else rr
                if o >= 0:
                    ks[dyn.CRASHED, o] = 0


# --- Python side ---------------------------------------------------------------------------------------
def draw_noise(rng: np.random.Generator, n_cav: int, n: int, n_max: int | None = None):
    """The legacy supervisor's random draws for one call, in this order: ``rng.random(n_cav)`` (the priority
    noise U(0, 1), CAVs in index order), then ``rng.uniform(0.95, 1.05, (n_cav, n_hdv, 2))``: for the i-th
    check (in priority order), for each HDV in index order, its [steering, acceleration] factors, used if that
    check predicts the HDV.  Returns (prio_u (n_cav,), gain (n_cav, 2, n_max) in the dynamics' gain rows
    [acceleration, steering], 1 for the CAVs and unused slots)."""
    prio_u = rng.random(n_cav)
    u = rng.uniform(1.0 - NOISE, 1.0 + NOISE, (n_cav, n - n_cav, 2))
    gain = np.ones((n_cav, 2, n if n_max is None else n_max))
    gain[:, 0, n_cav:n] = u[:, :, 1]
    gain[:, 1, n_cav:n] = u[:, :, 0]
    return prio_u, gain


def draw_count(n_cav: int, n: int) -> int:
    """Numbers one call draws: n_cav + 2 n_cav n_hdv."""
    return n_cav + 2 * n_cav * (n - n_cav)


class Workspace:
    """Preallocated scratch and outputs of :func:`legacy_kernel` for up to ``n_max`` vehicles, ``cav_max`` CAVs
    and horizons up to ``tn_max`` policy steps."""

    def __init__(self, n_max: int, cav_max: int, tn_max: int = TN_MAX):
        self.n_max, self.cav_max, self.tn_max = n_max, cav_max, tn_max
        c, nsub = max(cav_max, 1), SUBSTEPS * tn_max
        self.fs = np.zeros((dyn.NF, n_max))
        self.ks = np.zeros((dyn.NK, n_max), np.int64)
        self.traj = np.zeros((n_max, nsub, NP))
        self.tlen = np.zeros(n_max, np.int64)
        self.cf = np.zeros((dyn.NF, rules.N_ACTIONS))
        self.ck = np.zeros((dyn.NK, rules.N_ACTIONS), np.int64)
        self.ctraj = np.zeros((rules.N_ACTIONS, nsub, NP))
        self.mask = np.zeros(rules.N_ACTIONS, np.bool_)
        self.out_i = np.zeros((NI, c), np.int64)
        self.out_f = np.zeros((NFO, c))
        self.rep_i = np.zeros((c, nsub, 2), np.int64)
        self.rep_f = np.zeros((c, nsub, rules.N_ACTIONS))
        self.slots = np.zeros((c, 4), np.int64)

    def fits(self, n_max: int, n_cav: int, tn: int) -> bool:
        return self.n_max >= n_max and self.cav_max >= n_cav and self.tn_max >= tn


def run_kernel(state, proposed, tn: int, prio_u, gain, ws: Workspace) -> None:
    """Call :func:`legacy_kernel` on a :class:`~repro.sim.state.TrafficState` with a workspace (no checks)."""
    legacy_kernel(state.f, state.k, state.n, state.n_cav, proposed, prio_u, gain, SUBSTEPS * int(tn), ws.fs, ws.ks,
                  ws.traj, ws.tlen, ws.cf, ws.ck, ws.ctraj, ws.mask, ws.out_i, ws.out_f, ws.rep_i, ws.rep_f,
                  ws.slots)


@dataclass
class Replacement:
    """One predicted collision of an ego and the candidate that replaced it in the prediction."""

    substep: int  # sub-step of the collision (1..3 T_n)
    action: int  # the first argmax of the rooms
    rooms: np.ndarray  # (5,) per action (NaN: not a candidate)
    committed: bool  # the ego's first replacement (the executed action)


@dataclass
class LegacyReport:
    """What one legacy supervisor call decided and predicted.  Per-CAV arrays are in CAV index order;
    actions are indexed LANE_LEFT, IDLE, LANE_RIGHT, FASTER, SLOWER."""

    tn: int
    proposed: np.ndarray
    executed: np.ndarray
    order: list[int]  # CAV indices in check order (ascending priority)
    priority: np.ndarray
    headway_term: np.ndarray  # 0.5 log(hd / (1.2 v))
    prio_u: np.ndarray  # the U(0, 1) draws (p includes prio_u * 0.001)
    gain: np.ndarray  # (n_cav, 2, n) factors [acceleration, steering] per check (1 for the CAVs)
    slots: np.ndarray  # (n_cav, 4) neighbour slots (fl, rl, fr, rr) of each CAV's check, -1 = empty
    replacements: list[list[Replacement]]
    trajectories: np.ndarray  # (n, 3 tn, 5) each vehicle's last predicted trajectory (NaN: never propagated)
    ms: float = 0.0
    notes: dict = field(default_factory=dict)

    @property
    def conflict(self) -> list[int | None]:
        """Sub-step of each CAV's first predicted collision (None: none)."""
        return [r[0].substep if r else None for r in self.replacements]

    @property
    def interventions(self) -> np.ndarray:
        return self.executed != self.proposed


def decide(state, proposed, tn: int, prio_u, gain, report: bool = False, workspace: Workspace | None = None):
    """The legacy supervisor's decision on a ``TrafficState``-like state given the draws (:func:`draw_noise`).
    Returns (executed actions int64 (n_cav,), :class:`LegacyReport` or None)."""
    n, n_cav = int(state.n), int(state.n_cav)
    if tn < 1:
        raise ValueError(f"supervisor horizon T_n must be >= 1 policy step, got {tn}")
    proposed = np.ascontiguousarray(proposed, np.int64).reshape(-1)
    if proposed.shape[0] != n_cav:
        raise ValueError(f"expected {n_cav} proposed actions, got {proposed.shape[0]}")
    n_max = state.f.shape[1]
    ws = workspace if workspace is not None and workspace.fits(n_max, n_cav, tn) else \
        Workspace(n_max, max(n_cav, 1), max(tn, TN_MAX))
    prio_u = np.ascontiguousarray(prio_u, np.float64)
    gain = np.ascontiguousarray(gain, np.float64)
    t0 = time.perf_counter()
    run_kernel(state, proposed, tn, prio_u, gain, ws)
    ms = (time.perf_counter() - t0) * 1e3
    executed = ws.out_i[R_EXEC, :n_cav].copy()
    if not report:
        return executed, None
    nsub = SUBSTEPS * int(tn)
    reps = []
    for c in range(n_cav):
        reps.append([Replacement(int(ws.rep_i[c, m, 0]) + 1, int(ws.rep_i[c, m, 1]), ws.rep_f[c, m].copy(), m == 0)
                     for m in range(int(ws.out_i[R_NREP, c]))])
    traj = np.where((ws.tlen[:n] == nsub)[:, None, None], ws.traj[:n, :nsub], np.nan)
    rep = LegacyReport(tn=int(tn), proposed=proposed.copy(), executed=executed,
                       order=[int(i) for i in ws.out_i[R_ORDER, :n_cav]], priority=ws.out_f[F_PRIO, :n_cav].copy(),
                       headway_term=ws.out_f[F_HTERM, :n_cav].copy(), prio_u=prio_u[:n_cav].copy(),
                       gain=gain[:n_cav, :, :n].copy(), slots=ws.slots[:n_cav].copy(), replacements=reps,
                       trajectories=traj, ms=ms)
    return executed, rep


class LegacySupervisor(KernelSupervisor):
    """The authors' supervisor as coded (the module doc) of horizon ``tn`` as the env calls it
    (:class:`repro.sim.env.Supervisor`); reports are :class:`LegacyReport`."""

    mode, workspace_cls, draw = "legacy", Workspace, staticmethod(draw_noise)

    def _run(self, state, proposed, last_executed, draws, ws):  # the coded predictor reads only the proposals
        run_kernel(state, np.ascontiguousarray(proposed, np.int64), self.tn, *draws, ws)
        return ws.out_i[R_EXEC, :state.n_cav].copy()

    def _report(self, state, proposed, last_executed, draws, ws):
        return decide(state, proposed, self.tn, *draws, report=True, workspace=ws)
