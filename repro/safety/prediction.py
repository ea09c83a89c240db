"""The supervisor's prediction (DECISIONS.md §4): 3 T_n sub-steps of the simulator's own dynamics from the
current state with the CAVs' joint meta-actions and the HDVs' noisy commands (:func:`rollout`), scored by the
ego's predicted crash sub-step and its min-over-horizon safety margin (Eq. 11, :func:`safety_margin`).

A prediction is taped (4 phases per sub-step) so that the next one can be computed incrementally from it:
only the vehicles the changed actions can reach are re-simulated (:func:`_may_differ`, :func:`_near_anything`),
the others copied from the tape, bit for bit the full simulation's result (tests/safety pin this).  The
decision that runs these predictions is :func:`repro.safety.kernel.decide_kernel`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from repro.sim import dynamics as dyn
from repro.sim import road, road_kernels, rules

MARGIN_CAP = rules.HEADWAY_CAP  # 60 m: the headway rule's cap, also the lane-change margin's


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
        d = road_kernels.obstacle_of(road.LANE_NET[li])[0] - x[ego]
        if d < m:
            m = d
    return m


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
    lateral test on ``road_kernels.lateral_lower_bound`` (no trigonometry; a superset on a sine lane)."""
    s_v = road_kernels.longitudinal(lane, x, y)
    return -road.VEHICLE_LENGTH - EPS <= s_v < road.LANE_LENGTH[lane] + road.VEHICLE_LENGTH + EPS and \
        road_kernels.lateral_lower_bound(lane, x, y) <= road.LANE_WIDTH / 2 + 1.0 + EPS


@njit(cache=True)
def _front_reach(lane, s_i, x, y):
    """Whether a vehicle at (x, y) can be a front-vehicle candidate on ``lane`` for an ego at s_i."""
    return s_i - EPS <= road_kernels.longitudinal(lane, x, y) and _on_lane(lane, x, y)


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
    s_i = road_kernels.longitudinal(lane, x, y)
    for q in range(nd):
        d = dlist[q]
        if _front_reach(lane, s_i, fs[dyn.X, d], fs[dyn.Y, d]) or \
                _front_reach(lane, s_i, tf[b, p, dyn.X, d], tf[b, p, dyn.Y, d]):
            return True
    tl2 = road_kernels.next_lane(tl, x, y) if road_kernels.after_end(tl, x, y) else tl  # follow_road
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
    ox, oy = road_kernels.obstacle_of(net)
    return (ox - xd) ** 2 + (oy - yd) ** 2 <= CLOSE2


@njit(cache=True, inline="always")
def _near_anything_taped(tf, b, p, d, n, net):
    xd, yd = tf[b, p, dyn.X, d], tf[b, p, dyn.Y, d]
    for j in range(n):
        if j != d and (tf[b, p, dyn.X, j] - xd) ** 2 + (tf[b, p, dyn.Y, j] - yd) ** 2 <= CLOSE2:
            return True
    ox, oy = road_kernels.obstacle_of(net)
    return (ox - xd) ** 2 + (oy - yd) ** 2 <= CLOSE2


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
