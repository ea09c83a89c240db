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

The whole decision is one numba call (:func:`decide_kernel`) on the state arrays; the random draws are
made beforehand in Python from the environment's generator (:func:`draw_noise`), in a fixed order:
sigma for each CAV in index order, then [acceleration, steering] factors per HDV in index order.

The fast path takes the same decisions as predicting every candidate in full (tests/safety pin this)
with exact shortcuts: an ego that no vehicle (nor the obstacle) can reach within the horizon -- a bound
from the speed limits of the dynamics, :func:`reach_bounds` -- keeps its proposal without a prediction
(so does an ego already crashed, which cannot conflict); a prediction whose joint CAV actions give the state
the last complete one had after its meta-actions (equal actions, or another action with the same effect, e.g.
FASTER at the top speed level for IDLE: :func:`_same_meta_action`) is not re-run; a prediction is computed
incrementally from the last complete one, re-simulating only the vehicles its changed actions can reach
(:func:`rollout`); a proposal's safety
margin is computed (from the taped prediction) only when it conflicts; a candidate's prediction stops as
soon as it can no longer beat the best candidate so far.  None of them draws or skips a random number:
the draws are made before the decision, whatever it finds.  ``decide(..., report=True)`` predicts everything in full
and returns a :class:`SupervisorReport`.  docs/supervisor.md gives every choice and how it differs from
the authors' code.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from repro.safety.calls import KernelSupervisor
from repro.scenario import TN_MAX
from repro.sim import dynamics as dyn
from repro.sim import road, rules

# --- parameters (DECISIONS.md §4) -----------------------------------------------------------------
P_MERGE = 0.5  # p_m on the merge section
# L of p_d = x / L: the merge section's length, x measured from its start (road.LANE_START / LANE_LENGTH)
HEADWAY_TIME = rules.HEADWAY_TIME  # t_h = 1.2 s of p_h
SIGMA_STD = 0.001  # sigma ~ Normal(0, 0.001): read as the standard deviation (docs/supervisor.md)
NOISE = 0.05  # HDV command factors ~ U[1 - NOISE, 1 + NOISE]
MARGIN_CAP = rules.HEADWAY_CAP  # 60 m: the headway rule's cap, also the lane-change margin's
# Tie order after the proposal (paper: none; DECISIONS.md §4).
TIE_ORDER = (rules.IDLE, rules.SLOWER, rules.FASTER, rules.LANE_LEFT, rules.LANE_RIGHT)
_TIE_ORDER = np.array(TIE_ORDER, np.int64)

# Rows of the integer output array ``out_i`` (n_cav columns) and the float one ``out_f``.
R_EXEC, R_ORDER, R_CONFLICT, R_ROLLOUTS, R_BOUND = range(5)
NI = 5
# Rows of the integer scratch ``iw``.
W_ACTS, W_CAVSTEP, W_BASEACTS, W_BASESTEP, W_IND, W_JOIN, W_DLIST = range(7)
IW_ROWS = 7
F_PRIO, F_PM, F_PD, F_PH, F_REACH = range(5)
NFO = 5
# Candidate status (``cand_i[..., C_STATE]``).
NOT_EVALUATED, EVALUATED, PRUNED = 0, 1, 2
C_STATE, C_STEP = range(2)


# --- kernel ------------------------------------------------------------------------------------------
@njit(cache=True)
def priority_terms(f, k, n, i):
    """(p_m, p_d, p_h) of CAV i on the state (f, k)."""
    x, y, v, lane = f[dyn.X], f[dyn.Y], f[dyn.V], k[dyn.LANE]
    pm = pd = 0.0
    if road.IS_MERGE[lane[i]]:
        pm = P_MERGE
        pd = (x[i] - road.LANE_START[lane[i], 0]) / road.LANE_LENGTH[lane[i]]
    ph = 0.0
    if v[i] > 0:
        ph = -math.log(rules.headway_distance(i, x, y, lane, n) / (HEADWAY_TIME * v[i]))
    return pm, pd, ph


@njit(cache=True)
def safety_margin(f, k, n, ego, lane_change):
    """Eq. 11 at one (predicted) state: for a lane change the smallest centre x-distance to the vehicles in
    the ego's 4 neighbour slots (front/rear on the current and the target lane, shared rule) and, when the
    lane it is changing to is not one of the slot lanes (two through lanes: e.g. a-b-1 past x = 220, whose
    slots look at the ramp), to the front/rear vehicles of that target lane; else the distance headway
    (shared rule); both capped at 60 m and, while the ego is on the merge section, by the distance to the
    obstacle."""
    x, lane = f[dyn.X], k[dyn.LANE]
    li = lane[ego]
    if lane_change:
        m = MARGIN_CAP
        fl, rl, fr, rr = rules.neighbour_slots(ego, x, lane, n)
        for j in (fl, rl, fr, rr):
            if j >= 0:
                d = abs(x[j] - x[ego])
                if d < m:
                    m = d
        t = k[dyn.TLANE, ego]
        if t != li and road.LANE_ROAD[t] == road.LANE_ROAD[li] and not rules.slot_lane(li, x[ego], t):
            front, rear = rules.front_rear(ego, x, lane, n, t)
            for j in (front, rear):
                if j >= 0:
                    d = abs(x[j] - x[ego])
                    if d < m:
                        m = d
    else:
        m = rules.headway_distance(ego, x, f[dyn.Y], lane, n)
    if road.IS_MERGE[li]:
        d = road.obstacle_of(road.LANE_NET[li])[0] - x[ego]
        if d < m:
            m = d
    return m


@njit(cache=True)
def _beats(step_a, margin_a, step_b, margin_b, nsub):
    """Candidate a strictly better than b: later predicted crash (-1 = none = best), then larger margin."""
    ka = nsub + 1 if step_a < 0 else step_a
    kb = nsub + 1 if step_b < 0 else step_b
    if ka != kb:
        return ka > kb
    return margin_a > margin_b


@njit(cache=True)
def _prune(ego_step, rmin, best_step, best_margin):
    """Whether a candidate (so far: crash sub-step ``ego_step`` or -1, running min margin ``rmin``) can no
    longer be strictly better than the best one (``best_step`` -1 = safe, >= 1 = crash sub-step)."""
    if best_step == -1:
        return ego_step >= 0 or rmin <= best_margin
    return ego_step >= 0 and (ego_step < best_step or (ego_step == best_step and rmin <= best_margin))


# Acceptance tests of ``dynamics.neighbour_vehicles`` (within 1 m of the lane's edges, inside its
# longitudinal range, ahead of the ego for a front vehicle), widened by EPS so that they stay supersets of
# the dynamics' own tests whatever their floating-point path (a superset costs a re-computation, never
# exactness).
EPS = 1e-6


@njit(cache=True)
def _on_lane(lane, x, y):
    """Whether a point can pass the on-lane test (1 m margin) on ``lane``: its longitudinal range, and the
    lateral test on ``road.lateral_lower_bound`` (no trigonometry; a superset on a sine lane)."""
    s_v = road.longitudinal(lane, x, y)
    return -road.VEHICLE_LENGTH - EPS <= s_v < road.LANE_LENGTH[lane] + road.VEHICLE_LENGTH + EPS and \
        road.lateral_lower_bound(lane, x, y) <= road.LANE_WIDTH / 2 + 1.0 + EPS


@njit(cache=True)
def _front_reach(lane, s_i, x, y):
    """Whether a vehicle at (x, y) can be a front-vehicle candidate on ``lane`` for an ego at s_i."""
    return s_i - EPS <= road.longitudinal(lane, x, y) and _on_lane(lane, x, y)


@njit(cache=True, inline="always")
def _may_differ(fs, ks, tf, tk, b, p, i, dlist, nd):
    """Conservative test: could the low-level command of HDV i (not re-simulated, so its own state is the
    base prediction's) differ from the base prediction's, given the re-simulated vehicles ``dlist``?

    ``dynamics.act_one`` reads other vehicles only through (1) the front-vehicle search on its lane (a
    vehicle matters only as a front candidate), (2) the lane-change abort check (vehicles whose target lane
    is the ego's target lane) and (3) MOBIL (vehicles on its lane or a side lane).  Each is tested against
    the re-simulated vehicles' state here (``fs``, ``ks``) and in the base prediction (tape b, phase p:
    before ``act``; p + 1: after)."""
    if nd == 0:
        return False
    lane, tl = ks[dyn.LANE, i], ks[dyn.TLANE, i]
    x, y = fs[dyn.X, i], fs[dyn.Y, i]
    s_i = road.longitudinal(lane, x, y)
    for q in range(nd):
        d = dlist[q]
        if _front_reach(lane, s_i, fs[dyn.X, d], fs[dyn.Y, d]) or \
                _front_reach(lane, s_i, tf[b, p, dyn.X, d], tf[b, p, dyn.Y, d]):
            return True
    tl2 = road.next_lane(tl, x, y) if road.after_end(tl, x, y) else tl  # follow_road
    if lane != tl2:
        for q in range(nd):
            d = dlist[q]
            if ks[dyn.TLANE, d] == tl2 or tk[b, p, dyn.TLANE, d] == tl2 or tk[b, p + 1, dyn.TLANE, d] == tl2:
                return True
        return False
    if dyn.LANE_CHANGE_DELAY < fs[dyn.TIMER, i]:
        for q in range(nd):
            d = dlist[q]
            for c in range(3):
                ln = lane if c == 2 else road.LANE_SIDE[lane, c]
                if ln >= 0 and (_on_lane(ln, fs[dyn.X, d], fs[dyn.Y, d])
                                or _on_lane(ln, tf[b, p, dyn.X, d], tf[b, p, dyn.Y, d])):
                    return True
    return False


CLOSE2 = rules.LENGTH ** 2 * (1 + 1e-9) + 1e-9  # > the collision pre-check's squared centre distance


@njit(cache=True, inline="always")
def _near_anything(fs, d, n, net):
    """Whether vehicle d is within the collision pre-check distance of another vehicle or the obstacle of
    road ``net``."""
    xd, yd = fs[dyn.X, d], fs[dyn.Y, d]
    for j in range(n):
        if j != d and (fs[dyn.X, j] - xd) ** 2 + (fs[dyn.Y, j] - yd) ** 2 <= CLOSE2:
            return True
    ox, oy = road.obstacle_of(net)
    return (ox - xd) ** 2 + (oy - yd) ** 2 <= CLOSE2


@njit(cache=True, inline="always")
def _near_anything_taped(tf, b, p, d, n, net):
    xd, yd = tf[b, p, dyn.X, d], tf[b, p, dyn.Y, d]
    for j in range(n):
        if j != d and (tf[b, p, dyn.X, j] - xd) ** 2 + (tf[b, p, dyn.Y, j] - yd) ** 2 <= CLOSE2:
            return True
    ox, oy = road.obstacle_of(net)
    return (ox - xd) ** 2 + (oy - yd) ** 2 <= CLOSE2


# --- reach bound: egos no vehicle can reach keep their proposal without a prediction -------------------
# A collision needs two bodies' centres within rules.LENGTH (the collision test's pre-check, for vehicles and
# the obstacle alike), and a vehicle moves |v| dt per sub-step whatever its heading.  So a bound of |v| over
# the horizon bounds how far each vehicle can get; an ego whose distance to every other vehicle (and to the
# obstacle) exceeds the two reaches + LENGTH cannot crash in any prediction of the call -- whatever the
# actions, the noise factors or the other vehicles' crashes -- and its proposal stands, as its prediction
# would have found.  The speed bounds, per sub-step (DECISIONS §4's dynamics, dynamics.py):
# - an HDV's command is clip(IDM * g, -ACC_MAX, ACC_MAX) with IDM <= COMFORT_ACC_MAX, so v stays in
#   [v0 - ACC_MAX t, v0 + min(ACC_MAX, COMFORT_ACC_MAX g) t] while it is not crashed;
# - a CAV's command KP_A (target - v) with KP_A dt < 1 moves v toward the target speed without passing it,
#   and its target is its current one or, after FASTER, the next speed level of its speed;
# - a crash gives both vehicles the smaller |v| (the obstacle: 0), then a crashed vehicle brakes with -v:
#   |v| never grows past the bound it had;
# - the speed clamp at MAX_SPEED is never reached inside the bounds (checked, else nothing is pruned).
REACH_EPS = 1e-6  # m, far above the rounding of positions (~1e-13 m)


@njit(cache=True)
def reach_bounds(f0, k0, n, nsub, gain, reach) -> bool:
    """``reach[j]`` := an upper bound of the distance vehicle j can travel in ``nsub`` sub-steps (any
    prediction).  Returns False when some vehicle is outside the speed range the bound is proven for."""
    dt = dyn.DT
    for j in range(n):
        v0 = f0[dyn.V, j]
        if k0[dyn.CRASHED, j] != 0:  # brakes with -v from now on (or is stopped by another crash)
            reach[j] = abs(v0) * nsub * dt
            continue
        if k0[dyn.CAV, j] != 0:
            top = rules.SPEED_LEVELS[min(rules.speed_to_index(v0) + 1, rules.SPEED_LEVELS.shape[0] - 1)]
            b = max(abs(v0), abs(f0[dyn.TSPEED, j]), top)
            if b > dyn.MAX_SPEED:
                return False
            reach[j] = b * nsub * dt
            continue
        g = gain[0, j]
        up = dyn.ACC_MAX if g < 0 else min(dyn.ACC_MAX, dyn.COMFORT_ACC_MAX * g)
        if v0 + up * nsub * dt > dyn.MAX_SPEED or v0 - dyn.ACC_MAX * nsub * dt < -dyn.MAX_SPEED:
            return False
        d = 0.0
        for m in range(nsub):  # |v| before the m-th sub-step's move <= max(v0 + up t, -(v0 - ACC_MAX t))
            d += max(v0 + up * m * dt, dyn.ACC_MAX * m * dt - v0)
        reach[j] = d * dt
    return True


@njit(cache=True)
def _unreachable(f0, n, ego, reach, net) -> bool:
    """Whether no vehicle and not the obstacle can come within a collision's distance of the ego (its
    distance to each exceeds the reaches + LENGTH)."""
    x, y = f0[dyn.X, ego], f0[dyn.Y, ego]
    ox, oy = road.obstacle_of(net)
    if math.sqrt((ox - x) ** 2 + (oy - y) ** 2) <= reach[ego] + rules.LENGTH + REACH_EPS:
        return False
    for j in range(n):
        if j != ego and math.sqrt((f0[dyn.X, j] - x) ** 2 + (f0[dyn.Y, j] - y) ** 2) <= \
                reach[ego] + reach[j] + rules.LENGTH + REACH_EPS:
            return False
    return True


# Tape access by explicit indices and scalar loops: numba array views and slices cost more than the
# copies themselves at these sizes.
@njit(cache=True, inline="always")
def _tape_col(tf, tk, b, p, fs, ks, j):
    """Tape vehicle j's state at phase p of tape b."""
    for r in range(dyn.NF):
        tf[b, p, r, j] = fs[r, j]
    for r in range(dyn.NK):
        tk[b, p, r, j] = ks[r, j]


# The state fields each phase of a sub-step writes: a vehicle that is not re-simulated takes them from the
# base tape, and one that might differ is re-simulated only if they come out different.
_ACT_F, _ACT_K = (dyn.TIMER, dyn.STEER, dyn.ACC), (dyn.TLANE,)
_MOVE_F, _MOVE_K = (dyn.X, dyn.Y, dyn.H, dyn.V, dyn.TIMER), (dyn.LANE,)
_COLLIDE_F, _COLLIDE_K = (dyn.V,), (dyn.CRASHED,)


@njit(cache=True, inline="always")
def _same_meta_action(f0, k0, tf, tk, b, j, a) -> bool:
    """Whether CAV j's meta-action ``a`` on the start state gives what the prediction taped in tape b has at
    phase 0 (after its meta-actions; ``apply_meta_action`` writes only the target lane, speed index and target
    speed).  A prediction is a function of that state, so a CAV whose action differs from the taped one but
    gives the same state (e.g. FASTER at the top speed level instead of IDLE) follows the taped prediction."""
    tl, idx, ts = dyn._meta_action(a, f0[dyn.X, j], f0[dyn.Y, j], f0[dyn.V, j], k0[dyn.TLANE, j], k0[dyn.SIDX, j],
                                   f0[dyn.TSPEED, j])
    return tl == tk[b, 0, dyn.TLANE, j] and idx == tk[b, 0, dyn.SIDX, j] and ts == tf[b, 0, dyn.TSPEED, j]


@njit(cache=True, inline="always")
def _untape(fs, ks, tf, tk, b, p, j, fields_f, fields_k):
    """Vehicle j's ``fields`` := phase p of tape b."""
    for r in fields_f:
        fs[r, j] = tf[b, p, r, j]
    for r in fields_k:
        ks[r, j] = tk[b, p, r, j]


@njit(cache=True, inline="always")
def _differs_from_tape(fs, ks, tf, tk, b, p, j, fields_f, fields_k) -> bool:
    for r in fields_f:
        if fs[r, j] != tf[b, p, r, j]:
            return True
    for r in fields_k:
        if ks[r, j] != tk[b, p, r, j]:
            return True
    return False


@njit(cache=True, inline="always")
def _tape_all(tf, tk, b, p, fs, ks, n):
    for r in range(dyn.NF):
        for j in range(n):
            tf[b, p, r, j] = fs[r, j]
    for r in range(dyn.NK):
        for j in range(n):
            tk[b, p, r, j] = ks[r, j]


@njit(cache=True, inline="always")
def _copy_all(fs, ks, f0, k0, n):
    for r in range(dyn.NF):
        for j in range(n):
            fs[r, j] = f0[r, j]
    for r in range(dyn.NK):
        for j in range(n):
            ks[r, j] = k0[r, j]


@njit(cache=True)
def rollout(f0, k0, n, n_cav, acts, gain, nsub, ego, fs, ks, tf, tk, src, dst, inc, base_acts, in_d, join,
            dlist, stop, best_step, best_margin, traj, cav_step, margins=True):
    """Predict ``nsub`` = 3 T_n sub-steps from (f0, k0) with the CAV meta-actions ``acts`` (applied once at
    the start, IDLE at the later policy steps), in the scratch state (fs, ks), with the real dynamics.

    The prediction is taped in ``tf[dst], tk[dst]`` (4 phases per sub-step: after the meta-actions, after
    ``act``, after ``integrate``, after the collisions).  With ``inc`` it is computed incrementally from the
    base prediction taped in ``tf[src], tk[src]`` (made with the CAV actions ``base_acts``): only the
    vehicles whose state can differ from the base one are re-simulated (``in_d``/``dlist``, from phase
    ``join``), the others are copied; the result is bit for bit that of the full simulation.

    Returns (ego crash sub-step or -1, min safety margin of the ego over sub-steps 1..crash (or 1..nsub),
    sub-steps run (negative: pruned), number of re-simulated vehicles); without ``margins`` the margin is
    not computed (NaN; :func:`_taped_margin` computes it afterwards from the tapes).  ``cav_step[i]`` gets each CAV's
    first predicted crash sub-step (-1 none) among those run.  With ``stop`` it returns at the ego's crash
    and, given a best candidate (``best_step`` >= -1; -2 = none), as soon as this one cannot beat it.
    ``traj`` (nsub + 1, >= n, 2) gets x, y when it has room (a (1, 1, 2) dummy otherwise).
    """
    _copy_all(fs, ks, f0, k0, n)
    for i in range(n_cav):
        dyn.apply_meta_action(fs, ks, i, acts[i])
        cav_step[i] = -1
    nd = 0
    for j in range(n):
        # re-simulated: the CAVs whose meta-action gives another state than the base prediction's
        d = not inc or (j < n_cav and acts[j] != base_acts[j] and
                        not _same_meta_action(f0, k0, tf, tk, src, j, acts[j]))
        in_d[j] = d
        join[j] = 0
        if d:
            dlist[nd] = j
            nd += 1
    record = traj.shape[0] > nsub
    if record:
        for j in range(n):
            traj[0, j, 0] = fs[dyn.X, j]
            traj[0, j, 1] = fs[dyn.Y, j]
    lane_change = acts[ego] == rules.LANE_LEFT or acts[ego] == rules.LANE_RIGHT
    net = dyn.road_of(k0)
    was_crashed = k0[dyn.CRASHED, ego] != 0
    ego_step = -1
    rmin = np.inf
    for s in range(nsub):
        p = 4 * s
        if s > 0 and s % dyn.SUBSTEPS == 0:
            for i in range(n_cav):
                if in_d[i]:
                    dyn.apply_meta_action(fs, ks, i, rules.IDLE)
                elif inc:  # the base's IDLE meta-action (a non-re-simulated column equals the base's)
                    ks[dyn.TLANE, i] = tk[src, p, dyn.TLANE, i]
        if not inc:
            _tape_all(tf, tk, dst, p, fs, ks, n)
        else:
            for q in range(nd):
                _tape_col(tf, tk, dst, p, fs, ks, dlist[q])
        # act, in vehicle order
        if not inc:
            dyn.act(fs, ks, n, gain)
        else:
            for i in range(n):
                if in_d[i]:
                    dyn.act_one(fs, ks, n, i, gain)
                elif ks[dyn.CAV, i] == 0 and ks[dyn.CRASHED, i] == 0 and \
                        _may_differ(fs, ks, tf, tk, src, p, i, dlist, nd):
                    dyn.act_one(fs, ks, n, i, gain)
                    if _differs_from_tape(fs, ks, tf, tk, src, p + 1, i, _ACT_F, _ACT_K):
                        in_d[i] = True
                        join[i] = p + 1
                        dlist[nd] = i
                        nd += 1
                else:
                    _untape(fs, ks, tf, tk, src, p + 1, i, _ACT_F, _ACT_K)
        # integrate
        if not inc:
            _tape_all(tf, tk, dst, p + 1, fs, ks, n)
            dyn.integrate(fs, ks, n, dyn.DT)
            _tape_all(tf, tk, dst, p + 2, fs, ks, n)
        else:
            for q in range(nd):
                d = dlist[q]
                _tape_col(tf, tk, dst, p + 1, fs, ks, d)
                dyn.integrate_one(fs, ks, d, dyn.DT)
                _tape_col(tf, tk, dst, p + 2, fs, ks, d)
            for j in range(n):
                if not in_d[j]:
                    _untape(fs, ks, tf, tk, src, p + 2, j, _MOVE_F, _MOVE_K)
        # collisions: the shared rule; in an incremental prediction it can only differ from the base one
        # if a re-simulated vehicle is within the rule's pre-check distance of something (here or there)
        if not inc:
            rules.resolve_collisions(fs[dyn.X], fs[dyn.Y], fs[dyn.H], fs[dyn.V], ks[dyn.CRASHED], n, net)
            _tape_all(tf, tk, dst, p + 3, fs, ks, n)
        else:
            near = False
            for q in range(nd):
                d = dlist[q]
                if _near_anything(fs, d, n, net) or _near_anything_taped(tf, src, p + 2, d, n, net):
                    near = True
                    break
            if near:
                rules.resolve_collisions(fs[dyn.X], fs[dyn.Y], fs[dyn.H], fs[dyn.V], ks[dyn.CRASHED], n, net)
                for j in range(n):
                    if not in_d[j] and _differs_from_tape(fs, ks, tf, tk, src, p + 3, j, _COLLIDE_F, _COLLIDE_K):
                        in_d[j] = True
                        join[j] = p + 3
                        dlist[nd] = j
                        nd += 1
            else:
                for j in range(n):
                    if not in_d[j]:
                        _untape(fs, ks, tf, tk, src, p + 3, j, _COLLIDE_F, _COLLIDE_K)
            for q in range(nd):
                _tape_col(tf, tk, dst, p + 3, fs, ks, dlist[q])
        for i in range(n_cav):
            if cav_step[i] < 0 and ks[dyn.CRASHED, i] != 0 and k0[dyn.CRASHED, i] == 0:
                cav_step[i] = s + 1
        if record:
            for j in range(n):
                traj[s + 1, j, 0] = fs[dyn.X, j]
                traj[s + 1, j, 1] = fs[dyn.Y, j]
        if ego_step < 0:
            if margins:
                m = safety_margin(fs, ks, n, ego, lane_change)
                if m < rmin:
                    rmin = m
            if ks[dyn.CRASHED, ego] != 0 and not was_crashed:
                ego_step = s + 1
        if stop:
            if best_step >= -1 and _prune(ego_step, rmin, best_step, best_margin):
                return ego_step, rmin, -(s + 1), nd
            if ego_step >= 0:
                return ego_step, rmin if margins else np.nan, s + 1, nd
    return ego_step, rmin if margins else np.nan, nsub, nd


@njit(cache=True)
def _taped_margin(tf, tk, src, dst, inc, in_d, join, n, ego, lane_change, steps, fs, ks):
    """The ego's min safety margin over sub-steps 1..``steps`` of the prediction just taped in ``tf[dst]``
    (incremental: its re-simulated columns from their ``join`` phase on, the others in the base tape
    ``tf[src]``), from the post-collision states (phase 4 s + 3) ``rollout`` computes it on: the same floats,
    computed only when a proposal conflicts (its margin matters only then).  Uses (fs, ks) as scratch."""
    rmin = np.inf
    for s in range(steps):
        p = 4 * s + 3
        for j in range(n):
            b = dst if not inc or (in_d[j] and join[j] <= p) else src
            for r in range(dyn.NF):
                fs[r, j] = tf[b, p, r, j]
            for r in range(dyn.NK):
                ks[r, j] = tk[b, p, r, j]
        m = safety_margin(fs, ks, n, ego, lane_change)
        if m < rmin:
            rmin = m
    return rmin


@njit(cache=True)
def _rebase(tf, tk, src, dst, inc, dlist, nd, join, phases):
    """Make a complete prediction the base one; returns the new base tape index."""
    if not inc:
        return dst
    for q in range(nd):
        d = dlist[q]
        for p in range(join[d], phases):
            for r in range(dyn.NF):
                tf[src, p, r, d] = tf[dst, p, r, d]
            for r in range(dyn.NK):
                tk[src, p, r, d] = tk[dst, p, r, d]
    return src


@njit(cache=True, inline="always")
def _new_base(tf, tk, src, inc, dlist, nd, join, phases, acts, cav_step, base_acts, base_step, n_cav):
    """The complete prediction just run (tape 1 - src) becomes the base one (:func:`_rebase`), with its CAV
    actions and crash sub-steps; returns the new base tape index."""
    src = _rebase(tf, tk, src, 1 - src, inc, dlist, nd, join, phases)
    for j in range(n_cav):
        base_acts[j] = acts[j]
        base_step[j] = cav_step[j]
    return src


@njit(cache=True)
def decide_kernel(f0, k0, n, n_cav, proposed, last, sigma, gain, nsub, full, fs, ks, tf, tk, iw, mask, out_i,
                  out_f, cand_i, cand_f, joint, traj):
    """The whole supervisor decision (see the module doc).

    Inputs: state (f0, k0, n, n_cav), proposed and last-executed actions, sigma (n_cav), gain (2, >= n),
    nsub = 3 T_n.  ``full`` = report mode: every mask-valid candidate of every CAV predicted over the
    whole horizon by full simulations, no pruning, no reuse (the decisions are the same).  Scratch: fs, ks
    (like f0, k0), the tapes tf (2, >= 4 nsub, NF, >= n) and tk (2, >= 4 nsub, NK, >= n), iw (IW_ROWS,
    >= n) int64, mask (5,) bool.  Outputs: ``out_i`` rows R_EXEC (executed action), R_ORDER (CAV indices,
    highest priority first), R_CONFLICT (predicted crash sub-step of the proposal, -1 none), R_ROLLOUTS
    (predictions run for that CAV); ``out_f`` rows F_PRIO, F_PM, F_PD, F_PH; ``cand_i`` (n_cav, 5, 2)
    [status, crash sub-step], ``cand_f`` (n_cav, 5) margins, ``joint`` (n_cav, n_cav) the CAV actions
    assumed while checking each CAV; ``traj`` (n_cav, 5, nsub + 1, >= n, 2) or a (1, 1, 1, 1, 2) dummy.
    Returns the number of predictions run."""
    acts, cav_step, base_acts, base_step = iw[W_ACTS], iw[W_CAVSTEP], iw[W_BASEACTS], iw[W_BASESTEP]
    in_d, join, dlist = iw[W_IND], iw[W_JOIN], iw[W_DLIST]
    phases = 4 * nsub
    # 1. priorities, highest first (ties: lower index first)
    for i in range(n_cav):
        pm, pd, ph = priority_terms(f0, k0, n, i)
        out_f[F_PM, i] = pm
        out_f[F_PD, i] = pd
        out_f[F_PH, i] = ph
        out_f[F_PRIO, i] = pm + pd + ph + sigma[i]
    order = out_i[R_ORDER]
    for i in range(n_cav):
        order[i] = i
    for a in range(1, n_cav):  # insertion sort, stable
        c = order[a]
        b = a
        while b > 0 and out_f[F_PRIO, order[b - 1]] < out_f[F_PRIO, c]:
            order[b] = order[b - 1]
            b -= 1
        order[b] = c
    record = traj.shape[0] >= n_cav and traj.shape[2] > nsub
    dummy = np.zeros((1, 1, 2))
    # 2. the CAVs in priority order; ``acts`` = the committed joint prediction (decided / last executed)
    for i in range(n_cav):
        acts[i] = last[i]
        out_i[R_EXEC, i] = proposed[i]
        out_i[R_CONFLICT, i] = -1
        out_i[R_ROLLOUTS, i] = 0
        for a in range(rules.N_ACTIONS):
            cand_i[i, a, C_STATE] = NOT_EVALUATED
            cand_i[i, a, C_STEP] = -1
            cand_f[i, a] = np.nan
    have_base = False  # a complete prediction taped in tf[src] (CAV actions base_acts, crashes base_step)
    src = 0
    rollouts = 0
    reach = out_f[F_REACH]
    bounded = not full and reach_bounds(f0, k0, n, nsub, gain, reach)
    net = dyn.road_of(k0)
    for r in range(n_cav):
        ego = order[r]
        p = proposed[ego]
        acts[ego] = p
        for j in range(n_cav):
            joint[ego, j] = acts[j]
        out_i[R_BOUND, ego] = 0
        if not full and (k0[dyn.CRASHED, ego] != 0 or (bounded and _unreachable(f0, n, ego, reach, net))):
            out_i[R_BOUND, ego] = 1  # no vehicle can reach it: its proposal cannot conflict, nothing to predict
            continue
        rules.action_mask_row(f0[dyn.X, ego], f0[dyn.Y, ego], k0[dyn.LANE, ego], k0[dyn.SIDX, ego], mask)
        lane_change = p == rules.LANE_LEFT or p == rules.LANE_RIGHT
        # the proposal's prediction; nothing to simulate if the joint actions are the base prediction's
        same = have_base and not full
        if same:
            for j in range(n_cav):
                if base_acts[j] != acts[j] and not _same_meta_action(f0, k0, tf, tk, src, j, acts[j]):
                    same = False
                    break
        if same:
            step, margin = base_step[ego], np.nan
            if step >= 0:  # the base prediction is this one: its margin from the base tape
                margin = _taped_margin(tf, tk, src, src, False, in_d, join, n, ego, lane_change, step, fs, ks)
        else:
            inc = have_base and not full
            tr = traj[ego, p] if record else dummy
            # the first prediction runs the whole horizon even after a crash: it becomes the base
            step, margin, ran, nd = rollout(f0, k0, n, n_cav, acts, gain, nsub, ego, fs, ks, tf, tk, src,
                                            1 - src, inc, base_acts, in_d, join, dlist, have_base and not full,
                                            -2, 0.0, tr, cav_step, full)
            rollouts += 1
            out_i[R_ROLLOUTS, ego] += 1
            if step >= 0 and not full:  # a conflict: the margin now (before a rebase rewrites the base tape)
                margin = _taped_margin(tf, tk, src, 1 - src, inc, in_d, join, n, ego, lane_change, step, fs, ks)
            if ran == nsub and not full:
                src = _new_base(tf, tk, src, inc, dlist, nd, join, phases, acts, cav_step, base_acts, base_step, n_cav)
                have_base = True
        cand_i[ego, p, C_STATE] = EVALUATED
        cand_i[ego, p, C_STEP] = step
        cand_f[ego, p] = margin
        out_i[R_CONFLICT, ego] = step
        if step < 0 and not full:
            continue  # safe: the proposal stands
        # 3. conflict (or report mode): predict the mask-valid candidates, keep the best
        best_a = -1
        best_step, best_margin = -2, 0.0
        if mask[p]:
            best_a, best_step, best_margin = p, step, margin
        for t in range(_TIE_ORDER.shape[0]):
            a = _TIE_ORDER[t]
            if a == p or not mask[a]:
                continue
            acts[ego] = a
            tr = traj[ego, a] if record else dummy
            inc = have_base and not full
            s_a, m_a, ran, nd = rollout(f0, k0, n, n_cav, acts, gain, nsub, ego, fs, ks, tf, tk, src, 1 - src,
                                        inc, base_acts, in_d, join, dlist, not full,
                                        -2 if full else best_step, best_margin, tr, cav_step)
            rollouts += 1
            out_i[R_ROLLOUTS, ego] += 1
            cand_i[ego, a, C_STATE] = EVALUATED if ran > 0 else PRUNED
            cand_i[ego, a, C_STEP] = s_a
            cand_f[ego, a] = m_a
            if ran > 0 and (best_a < 0 or _beats(s_a, m_a, best_step, best_margin, nsub)):
                best_a, best_step, best_margin = a, s_a, m_a
                if ran == nsub and not full:
                    src = _new_base(tf, tk, src, inc, dlist, nd, join, phases, acts, cav_step, base_acts, base_step,
                                    n_cav)
                    have_base = True
        if step < 0:
            best_a = p  # report mode: a safe proposal stands whatever the candidates' margins
        out_i[R_EXEC, ego] = best_a
        acts[ego] = best_a
    return rollouts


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
        phases = 4 * 3 * tn_max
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
    return decide_kernel(state.f, state.k, n, n_cav, proposed, last_executed, sigma, gain, 3 * int(tn), full,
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
        traj = np.full((n_cav, rules.N_ACTIONS, 3 * tn + 1, n_max, 2), np.nan)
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
    n, n_cav, nsub = int(state.n), int(state.n_cav), 3 * int(tn)
    acts = np.ascontiguousarray(actions, np.int64).reshape(-1).copy()
    ws = Workspace(state.f.shape[1], n_cav, max(int(tn), 14))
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
