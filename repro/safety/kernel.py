"""The supervisor's decision as one numba call (:func:`decide_kernel`, the module doc of
:mod:`repro.safety.supervisor` describes it): the CAVs' priorities (Eq. 10, :func:`priority_terms`), the
reach bound that lets an ego no vehicle can reach keep its proposal unpredicted (:func:`reach_bounds`), and
the ranking of the candidates predicted by :mod:`repro.safety.prediction`; the layout of its scratch and
output arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from repro.safety.prediction import _new_base, _same_meta_action, _taped_margin, rollout
from repro.sim import dynamics as dyn
from repro.sim import road, road_kernels, rules

# --- parameters (DECISIONS.md §4) -----------------------------------------------------------------
P_MERGE = 0.5  # p_m on the merge section
# L of p_d = x / L: the merge section's length, x measured from its start (road.LANE_START / LANE_LENGTH)
HEADWAY_TIME = rules.HEADWAY_TIME  # t_h = 1.2 s of p_h
SIGMA_STD = 0.001  # sigma ~ Normal(0, 0.001): read as the standard deviation (docs/supervisor.md)
NOISE = 0.05  # HDV command factors ~ U[1 - NOISE, 1 + NOISE]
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
def _beats(step_a, margin_a, step_b, margin_b, nsub):
    """Candidate a strictly better than b: later predicted crash (-1 = none = best), then larger margin."""
    ka = nsub + 1 if step_a < 0 else step_a
    kb = nsub + 1 if step_b < 0 else step_b
    if ka != kb:
        return ka > kb
    return margin_a > margin_b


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
    ox, oy = road_kernels.obstacle_of(net)
    if math.sqrt((ox - x) ** 2 + (oy - y) ** 2) <= reach[ego] + rules.LENGTH + REACH_EPS:
        return False
    for j in range(n):
        if j != ego and math.sqrt((f0[dyn.X, j] - x) ** 2 + (f0[dyn.Y, j] - y) ** 2) <= \
                reach[ego] + reach[j] + rules.LENGTH + REACH_EPS:
            return False
    return True


# Tape access by explicit indices and scalar loops: numba array views and slices cost more than the
# copies themselves at these sizes.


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
