"""The scenario's rules, each defined once: collision test, headway, neighbour slots, reward, mask,
observation.

Every function works on the flat vehicle arrays of one scene (CAVs first, then HDVs) and is compiled
with numba, so the fast backend calls them inside its kernels, the highway backend calls them on
arrays read off its highway-env vehicles, and the safety supervisor calls them on predicted states.
The exact rules are those of the authors' code (reference-code.md §2.4, §3, §4, §5, §6.3) with the
decisions of DECISIONS.md §1; on the two through-lane road (§6, reference-code.md §8) the same rules
read that road's lanes (every road-specific lane relation comes from :mod:`repro.sim.road`'s tables),
the observation has 8 rows and the per-agent reward a lane-change cost.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from repro.scenario import (  # noqa: F401  (the actions and observation shapes, re-exported with the rules)
    ACTION_NAMES,
    FASTER,
    IDLE,
    LANE_LEFT,
    LANE_RIGHT,
    N_ACTIONS,
    OBS_FEATURES,
    OBS_VEHICLES,
    OBS_VEHICLES_BY_LANES,
    SLOWER,
)
from repro.sim import road, road_kernels
from repro.sim.road import (
    IS_MAIN,
    IS_MERGE,
    LANE_GROUP,
    MERGE_END,
    MERGE_START,
    OBSTACLE_LENGTH,
    OBSTACLE_WIDTH,
    SLOT_ALONG_X,
    SLOT_QUERY,
    SLOT_QUERY_ALONG,
)

# --- constants of the scenario (reference-code.md §2, §3, §4) -------------------------------------
LENGTH, WIDTH = 5.0, 2.0  # every vehicle
SPEED_LEVELS = np.array([10.0, 15.0, 20.0, 25.0, 30.0])  # MDPVehicle target speeds of the CAVs
PERCEPTION_DISTANCE = 6 * 30.0  # 6 * SPEED_MAX
OBS_X_RANGE = 5 * 30.0  # features_range: x in [-150, 150]
OBS_Y_RANGE = 12.0
OBS_V_RANGE = 1.5 * 30.0
HEADWAY_CAP = 60.0
HEADWAY_TIME = 1.2
REWARD_SPEED_RANGE = (10.0, 30.0)


@njit(cache=True)
def speed_to_index(speed):
    """Index of the nearest speed level (highway-env ``MDPVehicle.speed_to_index``, round-half-even)."""
    x = (speed - SPEED_LEVELS[0]) / (SPEED_LEVELS[-1] - SPEED_LEVELS[0])
    return int(min(max(np.round(x * (SPEED_LEVELS.shape[0] - 1)), 0.0), SPEED_LEVELS.shape[0] - 1.0))


# --- collision test (reference-code.md §2.4) -------------------------------------------------------
@njit(cache=True)
def _point_in_rotated_rectangle(px, py, cx, cy, length, width, angle):
    # The fork rotates by +angle (an upstream sign slip, harmless for |heading| <= 0.1): reproduced.
    c, s = math.cos(angle), math.sin(angle)
    dx, dy = px - cx, py - cy
    rx = c * dx - s * dy
    ry = s * dx + c * dy
    return -length / 2 <= rx <= length / 2 and -width / 2 <= ry <= width / 2


@njit(cache=True)
def _has_corner_inside(x1, y1, l1, w1, a1, x2, y2, l2, w2, a2):
    c, s = math.cos(a1), math.sin(a1)
    for i in range(9):
        # centre, 4 edge midpoints, 4 corners (the fork's order)
        if i == 0:
            px, py = 0.0, 0.0
        elif i == 1:
            px, py = -l1 / 2, 0.0
        elif i == 2:
            px, py = l1 / 2, 0.0
        elif i == 3:
            px, py = 0.0, -w1 / 2
        elif i == 4:
            px, py = 0.0, w1 / 2
        elif i == 5:
            px, py = -l1 / 2, -w1 / 2
        elif i == 6:
            px, py = -l1 / 2, w1 / 2
        elif i == 7:
            px, py = l1 / 2, -w1 / 2
        else:
            px, py = l1 / 2, w1 / 2
        qx = x1 + (c * px - s * py)
        qy = y1 + (s * px + c * py)
        if _point_in_rotated_rectangle(qx, qy, x2, y2, l2, w2, a2):
            return True
    return False


@njit(cache=True)
def boxes_collide(x1, y1, h1, l1, w1, x2, y2, h2, l2, w2):
    """The fork's collision test between a vehicle (1, length l1) and another body (2).

    5 m (= the vehicle's length) centre-distance pre-check, then rectangles scaled to 90 % tested by
    9 sample points in both directions.
    """
    # Far apart along one axis: the rounded centre distance is then > l1 too (a shortcut, same result).
    if abs(x2 - x1) > 2 * l1 or abs(y2 - y1) > 2 * l1:
        return False
    if math.sqrt((x2 - x1) ** 2 + (y2 - y1) ** 2) > l1:
        return False
    return _has_corner_inside(x1, y1, 0.9 * l1, 0.9 * w1, h1, x2, y2, 0.9 * l2, 0.9 * w2, h2) or \
        _has_corner_inside(x2, y2, 0.9 * l2, 0.9 * w2, h2, x1, y1, 0.9 * l1, 0.9 * w1, h1)


@njit(cache=True)
def vehicles_collide(x, y, h, i, j):
    return boxes_collide(x[i], y[i], h[i], LENGTH, WIDTH, x[j], y[j], h[j], LENGTH, WIDTH)


@njit(cache=True)
def hits_obstacle(x, y, h, i, net=0):
    """Vehicle i against the obstacle of road ``net``."""
    ox, oy = road_kernels.obstacle_of(net)
    return boxes_collide(x[i], y[i], h[i], LENGTH, WIDTH, ox, oy, 0.0, OBSTACLE_LENGTH, OBSTACLE_WIDTH)


@njit(cache=True, inline="always")
def resolve_collisions(x, y, h, v, crashed, n, net=0):
    """Collision handling after a simulation sub-step on road ``net``; mutates ``v`` and ``crashed``.

    Every vehicle, in order, checks every other vehicle (ordered pairs) and then the obstacle; a vehicle
    already crashed checks nothing more.  A vehicle-vehicle hit gives both the speed of smaller
    magnitude, an obstacle hit stops the vehicle.  Returns whether the obstacle was hit.
    """
    obstacle_hit = False
    for i in range(n):
        for j in range(n):
            if crashed[i]:
                break
            if j == i:
                continue
            if vehicles_collide(x, y, h, i, j):
                s = v[i] if abs(v[i]) <= abs(v[j]) else v[j]
                v[i] = s
                v[j] = s
                crashed[i] = True
                crashed[j] = True
        if not crashed[i] and hits_obstacle(x, y, h, i, net):
            v[i] = v[i] if abs(v[i]) <= 0.0 else 0.0
            crashed[i] = True
            obstacle_hit = True
    return obstacle_hit


# --- headway and neighbour slots (reference-code.md §4.1, §6.3) ------------------------------------
# (numba wraps calls that pass arrays in reference-count updates: the per-CAV work calls scalar helpers
# and one loop per query.)
@njit(cache=True)
def _route_next(lane_i, x_i, y_i):
    """The lane after the ego's whose vehicles also count for its headway; none (-1) on the merge
    section."""
    return road_kernels.next_lane(lane_i, x_i, y_i) if not IS_MERGE[lane_i] else -1


@njit(cache=True)
def _headway(i, x, lane, n, nxt):
    hd = HEADWAY_CAP
    for j in range(n):
        if j == i or x[j] <= x[i]:
            continue
        if lane[j] == lane[i] or (nxt >= 0 and lane[j] == nxt):
            d = x[j] - x[i]
            if d < hd:
                hd = d
    return hd


@njit(cache=True)
def headway_distance(i, x, y, lane, n):
    """Centre x-distance to the nearest vehicle ahead on the ego's lane (or on its next lane unless the
    ego is on the merge section), capped at 60 m; the obstacle is ignored."""
    return _headway(i, x, lane, n, _route_next(lane[i], x[i], y[i]))


@njit(cache=True)
def _slot_queries(lane_i, x_i):
    """Query lanes of the left and the right slot pair of an ego on ``lane_i`` (-1: the pair stays
    empty); see ``neighbour_slots`` (the tables: :mod:`repro.sim.road`)."""
    if x_i > SLOT_ALONG_X[lane_i]:
        return SLOT_QUERY_ALONG[lane_i, 0], SLOT_QUERY_ALONG[lane_i, 1]
    return SLOT_QUERY[lane_i, 0], SLOT_QUERY[lane_i, 1]


@njit(cache=True)
def _front_rear_step(j, x_j, x_i, front, x_front, rear, x_rear):
    """One candidate j of a front/rear search: nearest ahead (x >= ego x) and behind (x < ego x) by
    world x, first in vehicle order on ties; (front, its x, rear, its x) updated."""
    if x_j >= x_i:
        if front < 0 or x_j < x_front:
            return j, x_j, rear, x_rear
    elif rear < 0 or x_j > x_rear:
        return front, x_front, j, x_j
    return front, x_front, rear, x_rear


@njit(cache=True, inline="always")
def neighbour_slots(i, x, lane, n):
    """The 4 neighbour slots (front_left, rear_left, front_right, rear_right) of vehicle i, -1 = empty.

    One pair of slots looks at the ego's own lane, the other at a partner lane; "left" = the pair whose
    lane has the smaller y (the main-road side).  Single through lane (the authors' rule): a main-road ego
    fills the left slots from its own lane group and the right slots from the merge section (on b-c-0) or
    the sine ramp (on a-b-0 past x = 220); a ramp ego fills the right slots from its own lane group and
    the left ones from b-c-0 (on b-c-1) or a-b-0 (on k-b-0).  In general the partner is the side lane
    toward the ramp, else the other side lane, and the ramp-side through lane of a-b and the sine ramp
    are partners past the ramp's start (``road.SLOT_QUERY``, ``SLOT_QUERY_ALONG``).  A slot pair holds the
    nearest vehicle ahead / behind among those whose lane is in the query lane's group (``LANE_GROUP``).
    """
    q_left, q_right = _slot_queries(lane[i], x[i])
    fl = rl = fr = rr = -1
    x_fl = x_rl = x_fr = x_rr = 0.0
    x_i = x[i]
    for j in range(n):
        if j == i:
            continue
        if q_left >= 0 and LANE_GROUP[q_left, lane[j]]:
            fl, x_fl, rl, x_rl = _front_rear_step(j, x[j], x_i, fl, x_fl, rl, x_rl)
        if q_right >= 0 and LANE_GROUP[q_right, lane[j]]:
            fr, x_fr, rr, x_rr = _front_rear_step(j, x[j], x_i, fr, x_fr, rr, x_rr)
    return fl, rl, fr, rr


@njit(cache=True)
def own_slot_pair(lane_i, x_i):
    """Which slot pair of ``neighbour_slots`` looks at the ego's own lane: 0 = the left one (main-road
    egos of the single through-lane road), 1 = the right one (ramp egos)."""
    q_left, _ = _slot_queries(lane_i, x_i)
    return 0 if q_left == lane_i else 1


@njit(cache=True)
def slot_lane(lane_i, x_i, q):
    """Whether lane q is one of the two lanes the neighbour slots of an ego on ``lane_i`` at x look at."""
    q_left, q_right = _slot_queries(lane_i, x_i)
    return q == q_left or q == q_right


@njit(cache=True)
def front_rear(i, x, lane, n, q):
    """The nearest vehicle ahead and behind vehicle i (by world x, -1 = none) among those whose lane is in
    query lane q's group: one slot pair of ``neighbour_slots``, for any lane q."""
    front = rear = -1
    x_front = x_rear = 0.0
    for j in range(n):
        if j != i and LANE_GROUP[q, lane[j]]:
            front, x_front, rear, x_rear = _front_rear_step(j, x[j], x[i], front, x_front, rear, x_rear)
    return front, rear


# --- rewards (reference-code.md §4) ----------------------------------------------------------------
@njit(cache=True)
def merging_cost(x):
    """r_m = -exp(-(x - L)^2 / (10 L)) with x measured on the 100 m merge section (paper Fig. 3)."""
    return -math.exp(-((x - MERGE_END) ** 2) / (10 * (MERGE_END - MERGE_START)))


@njit(cache=True)
def _agent_reward(v_i, x_i, lane_i, crashed_i, headway, w_c, w_s, w_h, w_m, w_l, changed_i):
    """``agent_reward`` of a CAV from its scalars, its ``headway_distance`` and whether it changed lanes."""
    lo, hi = REWARD_SPEED_RANGE
    r_s = min(max(0.0 + (v_i - lo) * (1.0 - 0.0) / (hi - lo), 0.0), 1.0)
    r_m = merging_cost(x_i) if IS_MERGE[lane_i] else 0.0
    r_h = 0.0
    if v_i > 0:
        q = headway / (HEADWAY_TIME * v_i)
        if q < 1.0:  # log(q) >= 0 otherwise, and only min(r_h, 0) counts: the log is skipped
            r_h = math.log(q)
    r = w_c * (-1.0 * crashed_i) + w_s * r_s + w_m * r_m + w_h * (r_h if r_h < 0 else 0.0)
    if changed_i:  # r_l = -1 (paper §V-G); r_l = 0 adds nothing (so the sum's floats stay those without it)
        r += w_l * -1.0
    return r


@njit(cache=True)
def agent_reward(i, x, y, v, lane, crashed, n, w_c, w_s, w_h, w_m, w_l=0.0, changed_i=False):
    """Per-agent reward r = -w_c*crashed + w_s*r_s + w_m*r_m + w_h*min(r_h, 0) + w_l*r_l, with r_l = -1
    when the CAV changed lanes on this step (``lane_changes``), else 0."""
    return _agent_reward(v[i], x[i], lane[i], crashed[i], headway_distance(i, x, y, lane, n), w_c, w_s, w_h,
                         w_m, w_l, changed_i)


@njit(cache=True)
def lane_change_into(actions, mask, n_cav, out):
    """``out[i]`` = CAV i changed lanes on the step: its executed meta-action is LANE_LEFT or LANE_RIGHT
    and valid under the action mask of the state it was taken in (``mask``: that step's masks)."""
    for i in range(n_cav):
        a = actions[i]
        out[i] = (a == LANE_LEFT or a == LANE_RIGHT) and mask[i, a]


@njit(cache=True)
def lane_changes(actions, mask, n_cav):
    """r_l's event per CAV (see ``lane_change_into``)."""
    out = np.zeros(n_cav, np.bool_)
    lane_change_into(actions, mask, n_cav, out)
    return out


@njit(cache=True)
def rewards_into(x, y, v, lane, crashed, is_cav, n, n_cav, w_c, w_s, w_h, w_m, w_l, changed, agent, local):
    """``rewards`` written into ``agent[:n_cav]`` and ``local[:n_cav]``; returns the global reward.
    ``changed``: who changed lanes on the step (``lane_changes``; None = nobody)."""
    for i in range(n_cav):  # agent_reward(i, ...), its helpers called directly
        hd = _headway(i, x, lane, n, _route_next(lane[i], x[i], y[i]))
        changed_i = False if changed is None else changed[i]  # (None: resolved at compile time)
        agent[i] = _agent_reward(v[i], x[i], lane[i], crashed[i], hd, w_c, w_s, w_h, w_m, w_l, changed_i)
    for i in range(n_cav):
        fl, rl, fr, rr = neighbour_slots(i, x, lane, n)
        total, count = agent[i], 1
        for j in (fl, rl, fr, rr):
            if j >= 0 and is_cav[j]:
                total += agent[j]
                count += 1
        local[i] = total / count
    return agent[:n_cav].sum() / n_cav if n_cav > 0 else 0.0


@njit(cache=True)
def rewards(x, y, v, lane, crashed, is_cav, n, n_cav, w_c, w_s, w_h, w_m):
    """(per-agent reward, regional "local" reward, global reward) for the n_cav CAVs, nobody having
    changed lanes (``rewards_lane_changes`` otherwise).

    The regional reward of a CAV is the mean of the per-agent rewards of itself and of the CAVs among
    its 4 neighbour slots; the global reward is the mean over all CAVs, crashed ones included.
    """
    agent = np.empty(n_cav)
    local = np.empty(n_cav)
    glob = rewards_into(x, y, v, lane, crashed, is_cav, n, n_cav, w_c, w_s, w_h, w_m, 0.0, None, agent, local)
    return agent, local, glob


@njit(cache=True)
def rewards_lane_changes(x, y, v, lane, crashed, is_cav, n, n_cav, w_c, w_s, w_h, w_m, w_l, changed):
    """``rewards`` with the lane-change cost w_l * r_l of the CAVs that ``changed`` lanes on the step."""
    agent = np.empty(n_cav)
    local = np.empty(n_cav)
    glob = rewards_into(x, y, v, lane, crashed, is_cav, n, n_cav, w_c, w_s, w_h, w_m, w_l, changed, agent, local)
    return agent, local, glob


# --- action mask (reference-code.md §5.2, per vehicle: the aliasing bug fixed) ---------------------
@njit(cache=True, inline="always")
def action_mask_row(x, y, lane, speed_index, out):
    out[:] = False
    out[IDLE] = True
    left, right = road.LANE_SIDE[lane, 0], road.LANE_SIDE[lane, 1]
    if left >= 0 and road_kernels.is_reachable_from(left, x, y):
        out[LANE_LEFT] = True
    if right >= 0 and road_kernels.is_reachable_from(right, x, y):
        out[LANE_RIGHT] = True
    if speed_index < SPEED_LEVELS.shape[0] - 1:
        out[FASTER] = True
    if speed_index > 0:
        out[SLOWER] = True


@njit(cache=True)
def action_masks_into(x, y, lane, speed_index, n_cav, out):
    """``action_masks`` written into ``out[:n_cav]``."""
    for i in range(n_cav):
        action_mask_row(x[i], y[i], lane[i], speed_index[i], out[i])


@njit(cache=True)
def action_masks(x, y, lane, speed_index, n_cav):
    mask = np.zeros((n_cav, N_ACTIONS), np.bool_)
    action_masks_into(x, y, lane, speed_index, n_cav, mask)
    return mask


# --- observation (reference-code.md §3) ------------------------------------------------------------
@njit(cache=True)
def _lmap(v, lo, hi):
    return -1.0 + (v - lo) * (1.0 - -1.0) / (hi - lo)


@njit(cache=True)
def observe_row(i, x, y, h, v, lane, n, out):
    """Kinematics observation of vehicle i into ``out`` (N x 5, N = 5 or 8 rows): ego row absolute, the
    N - 1 nearest others (Euclidean distance < 180 m, sorted by |longitudinal distance| on the ego's
    lane, stable) relative, normalised to [-1, 1] by the feature ranges without clipping, missing rows
    zero."""
    scratch = np.empty((3, n))
    _velocities(h, v, n, scratch[1], scratch[2])
    _observe_row(i, x, y, scratch[1], scratch[2], lane, n, out, np.empty(n, np.int64), scratch[0])


@njit(cache=True)
def _velocities(h, v, n, vx, vy):
    for j in range(n):
        vx[j] = v[j] * math.cos(h[j])
        vy[j] = v[j] * math.sin(h[j])


@njit(cache=True, inline="always")
def _observe_row(i, x, y, vx, vy, lane, n, out, cand, key):
    """``observe_row`` from the velocity components (``_velocities``) and with scratch arrays (``cand``,
    ``key``: n entries) from the caller; ``out`` may be float32 (each value is rounded once, when
    stored)."""
    out[:, :] = 0.0
    li = lane[i]
    s_i = road_kernels.longitudinal(li, x[i], y[i])
    vx_i, vy_i = vx[i], vy[i]
    m = 0
    for j in range(n):
        if j == i:
            continue
        if math.sqrt((x[j] - x[i]) ** 2 + (y[j] - y[i]) ** 2) < PERCEPTION_DISTANCE:
            s_j = road_kernels.longitudinal(li, x[j], y[j])
            k = abs(s_j - s_i)
            # stable insertion sort by |lane distance|
            p = m
            while p > 0 and key[p - 1] > k:
                key[p] = key[p - 1]
                cand[p] = cand[p - 1]
                p -= 1
            key[p] = k
            cand[p] = j
            m += 1
    out[0, 0] = 1.0
    out[0, 1] = _lmap(x[i], -OBS_X_RANGE, OBS_X_RANGE)
    out[0, 2] = _lmap(y[i], -OBS_Y_RANGE, OBS_Y_RANGE)
    out[0, 3] = _lmap(vx_i, -OBS_V_RANGE, OBS_V_RANGE)
    out[0, 4] = _lmap(vy_i, -OBS_V_RANGE, OBS_V_RANGE)
    for r in range(min(m, out.shape[0] - 1)):
        j = cand[r]
        out[r + 1, 0] = 1.0
        out[r + 1, 1] = _lmap(x[j] - x[i], -OBS_X_RANGE, OBS_X_RANGE)
        out[r + 1, 2] = _lmap(y[j] - y[i], -OBS_Y_RANGE, OBS_Y_RANGE)
        out[r + 1, 3] = _lmap(vx[j] - vx_i, -OBS_V_RANGE, OBS_V_RANGE)
        out[r + 1, 4] = _lmap(vy[j] - vy_i, -OBS_V_RANGE, OBS_V_RANGE)


@njit(cache=True)
def observe_into(x, y, h, v, lane, n, n_cav, out):
    """``observe`` written into ``out[:n_cav]`` (float32 or float64, n_cav x N x 5: N rows per CAV)."""
    _observe_into(x, y, h, v, lane, n, n_cav, out, np.empty(n, np.int64), np.empty((3, n)))


@njit(cache=True)
def _observe_into(x, y, h, v, lane, n, n_cav, out, cand, scratch):
    """``observe_into`` with scratch arrays from the caller: ``cand`` (>= n ints), ``scratch`` (3 x >= n)."""
    key, vx, vy = scratch[0], scratch[1], scratch[2]
    _velocities(h, v, n, vx, vy)
    for i in range(n_cav):
        _observe_row(i, x, y, vx, vy, lane, n, out[i], cand, key)


@njit(cache=True)
def observe(x, y, h, v, lane, n, n_cav, rows=OBS_VEHICLES):
    """(n_cav, rows, 5) float32 observations (``observe_row``)."""
    obs = np.zeros((n_cav, rows, OBS_FEATURES), np.float32)
    observe_into(x, y, h, v, lane, n, n_cav, obs)
    return obs


# --- episode-level predicates ----------------------------------------------------------------------
@njit(cache=True)
def on_main_road(lane):
    return IS_MAIN[lane]
