"""Vehicle dynamics on arrays: the authors' highway-env fork, compiled with numba.

This is the fast backend's physics, written from highway-env 1.12.1's formulas with the fork's
overrides (docs: highway-env-1.12-vs-fork.md): MDPVehicle CAVs with 5 speed levels and P
controllers, IDM + MOBIL HDVs (old act order, fork constants), the kinematic bicycle, lane-index
update, and the shared collision rule of :mod:`repro.sim.rules`.  The highway backend runs the same
physics through highway-env's classes; ``tests/sim/test_parity.py`` pins the two together.

A scene's state is two small arrays, struct-of-arrays over vehicle slots (CAVs first):

- ``f`` float64 (NF, n_max): X, Y, H (heading), V (speed), TSPEED (target speed), TIMER (MOBIL timer),
  STEER, ACC (the last low-level action);
- ``k`` int64 (NK, n_max): LANE (current lane code), TLANE (target lane code), SIDX (CAV speed index,
  -1 for HDVs), CAV (1 for CAVs), CRASHED.

``gain`` (2, n_max) multiplies each vehicle's [acceleration, steering] command: ones in the real
simulation, the supervisor's 5 % noise factors in its predictions (one code path for both).

``policy_step_commands`` drives the CAVs by continuous [acceleration, steering] commands instead of
meta-actions (the MPC benchmark): the command replaces the P controllers' output, everything else
(HDVs, integration, collisions) is the same code.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from repro.scenario import DT, SUBSTEPS  # noqa: F401  (the clock, re-exported with the dynamics)
from repro.sim import road, road_kernels, rules

X, Y, H, V, TSPEED, TIMER, STEER, ACC = range(8)
NF = 8
LANE, TLANE, SIDX, CAV, CRASHED = range(5)
NK = 5
OBSTACLE = -2  # index standing for the obstacle where a "vehicle or object" is expected
NONE = -1

# ControlledVehicle (highway-env 1.12.1, same values as the fork)
TAU_ACC, TAU_HEADING, TAU_LATERAL = 0.6, 0.2, 0.6
TAU_PURSUIT = 0.5 * TAU_HEADING
KP_A = 1 / TAU_ACC
KP_HEADING = 1 / TAU_HEADING
KP_LATERAL = 1 / TAU_LATERAL
MAX_STEERING_ANGLE = np.pi / 3
MAX_SPEED = 40.0
# IDMVehicle with the fork's MOBIL constants
ACC_MAX = 6.0
COMFORT_ACC_MAX = 3.0
COMFORT_ACC_MIN = -5.0
DISTANCE_WANTED = 5.0 + rules.LENGTH
TIME_WANTED = 1.5
DELTA = 4.0
POLITENESS = 0.0
LANE_CHANGE_MIN_ACC_GAIN = 0.1
LANE_CHANGE_MAX_BRAKING_IMPOSED = 9.0
LANE_CHANGE_DELAY = 1.0


@njit(cache=True)
def not_zero(x):
    eps = 1e-2
    if abs(x) > eps:
        return x
    elif x >= 0:
        return eps
    return -eps


@njit(cache=True)
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


# --- neighbours and IDM --------------------------------------------------------------------------
# Performance note: numba wraps every call that passes an array to a (non-inlined) compiled function in
# reference-count updates (atomic, a few ns each), so the per-vehicle hot path below calls scalar helpers
# (``_leader``'s search aside); the public array functions are thin wrappers around the same helpers.
@njit(cache=True)
def _pos(f, j, lane):
    """Position of vehicle j, or of the obstacle of ``lane``'s road."""
    if j == OBSTACLE:
        return road_kernels.obstacle_of(road.LANE_NET[lane])
    return f[X, j], f[Y, j]


@njit(cache=True)
def _velocity(speed, heading):
    return speed * math.cos(heading), speed * math.sin(heading)


@njit(cache=True)
def _neighbours(f, n, ego, lane):
    """``neighbour_vehicles`` plus the longitudinal coordinates on ``lane`` of the ego and of the front
    vehicle (s_front - s_ego is then ``lane_distance_to`` when ``lane`` is the ego's lane)."""
    s = road_kernels.longitudinal(lane, f[X, ego], f[Y, ego])
    front, rear = NONE, NONE
    s_front, s_rear = 0.0, 0.0
    s_lo, s_hi = -road.VEHICLE_LENGTH, road.LANE_LENGTH[lane] + road.VEHICLE_LENGTH
    for j in range(n + 1):
        if j == ego:
            continue
        c = OBSTACLE if j == n else j
        px, py = _pos(f, c, lane)
        # cheap rejections first (same outcome as on_lane: its longitudinal range, then a lower bound of
        # |lateral| that spares a sine lane's trigonometry)
        s_v = road_kernels.longitudinal(lane, px, py)
        if not s_lo <= s_v < s_hi:
            continue
        if road_kernels.lateral_lower_bound(lane, px, py) > road.LANE_WIDTH / 2 + 1.0:
            continue
        _, lat_v = road_kernels.local_coordinates(lane, px, py)
        if not road_kernels.on_lane(lane, s_v, lat_v, 1.0):
            continue
        if s <= s_v and (front == NONE or s_v <= s_front):
            s_front, front = s_v, c
        if s_v < s and (rear == NONE or s_v > s_rear):
            s_rear, rear = s_v, c
    return front, rear, s, s_front


@njit(cache=True)
def neighbour_vehicles(f, n, ego, lane):
    """Preceding and following vehicle (or the obstacle) of ``ego`` projected on ``lane``:
    candidates within 1 m of the lane's edge, the front one with the smallest s >= s_ego (last on ties),
    the rear one with the largest s < s_ego (highway-env ``Road.neighbour_vehicles``, merge-v0)."""
    front, rear, _, _ = _neighbours(f, n, ego, lane)
    return front, rear


@njit(cache=True)
def _desired_gap(v, h, fvx, fvy):
    """IDM desired gap of a vehicle (speed v, heading h) behind one of velocity (fvx, fvy)."""
    cx, cy = math.cos(h), math.sin(h)
    evx, evy = v * cx, v * cy
    dv = (evx - fvx) * cx + (evy - fvy) * cy
    ab = -COMFORT_ACC_MAX * COMFORT_ACC_MIN
    return DISTANCE_WANTED + v * TIME_WANTED + v * dv / (2 * np.sqrt(ab))


@njit(cache=True)
def _front_velocity(f, front):
    if front == OBSTACLE:
        return 0.0, 0.0
    return _velocity(f[V, front], f[H, front])


@njit(cache=True)
def desired_gap(f, ego, front):
    fvx, fvy = _front_velocity(f, front)
    return _desired_gap(f[V, ego], f[H, ego], fvx, fvy)


@njit(cache=True)
def lane_distance_to(f, k, ego, other):
    lane = k[LANE, ego]
    ox, oy = _pos(f, other, lane)
    return road_kernels.longitudinal(lane, ox, oy) - road_kernels.longitudinal(lane, f[X, ego], f[Y, ego])


@njit(cache=True)
def _idm(v, target_speed, h, has_front, d, fvx, fvy):
    """IDM on scalars: free-road term, minus the interaction term behind a front vehicle at lane
    distance d with velocity (fvx, fvy)."""
    acc = COMFORT_ACC_MAX * (1 - np.power(max(v, 0.0) / abs(not_zero(target_speed)), DELTA))
    if has_front:
        acc -= COMFORT_ACC_MAX * np.power(_desired_gap(v, h, fvx, fvy) / not_zero(d), 2)
    return acc


@njit(cache=True)
def idm_acceleration(f, k, ego, front):
    """IDM acceleration of ``ego`` behind ``front`` (NONE = free road); 0 for no/obstacle ego."""
    if ego < 0:
        return 0.0
    if front == NONE:
        return _idm(f[V, ego], f[TSPEED, ego], f[H, ego], False, 0.0, 0.0, 0.0)
    fvx, fvy = _front_velocity(f, front)
    return _idm(f[V, ego], f[TSPEED, ego], f[H, ego], True, lane_distance_to(f, k, ego, front), fvx, fvy)


# --- controllers -----------------------------------------------------------------------------------
@njit(cache=True)
def _steering(target_lane, x, y, v, h):
    """``steering_control`` on scalars."""
    s, r = road_kernels.local_coordinates(target_lane, x, y)
    future_heading = road_kernels.heading_at(target_lane, s + v * TAU_PURSUIT)
    lateral_speed_command = -KP_LATERAL * r
    heading_command = np.arcsin(_clip(lateral_speed_command / not_zero(v), -1.0, 1.0))
    heading_ref = future_heading + _clip(heading_command, -np.pi / 4, np.pi / 4)
    heading_rate_command = KP_HEADING * road_kernels.wrap_to_pi(heading_ref - h)
    slip_angle = np.arcsin(_clip(rules.LENGTH / 2 / not_zero(v) * heading_rate_command, -1.0, 1.0))
    return _clip(slip_angle, -MAX_STEERING_ANGLE, MAX_STEERING_ANGLE)


@njit(cache=True)
def steering_control(f, i, target_lane):
    """Cascade of P controllers toward the target lane's centre line; the fork uses the slip angle
    directly as the wheel angle (no atan(2 tan beta) conversion)."""
    return _steering(target_lane, f[X, i], f[Y, i], f[V, i], f[H, i])


@njit(cache=True)
def _followed_lane(target_lane, x, y):
    """The target lane after ``follow_road`` (scalars)."""
    if road_kernels.after_end(target_lane, x, y):
        return road_kernels.next_lane(target_lane, x, y)
    return target_lane


@njit(cache=True)
def follow_road(f, k, i):
    k[TLANE, i] = _followed_lane(k[TLANE, i], f[X, i], f[Y, i])


@njit(cache=True)
def _meta_action(action, x, y, v, target_lane, speed_index, target_speed):
    """``apply_meta_action`` on scalars: the new (target lane, speed index, target speed)."""
    if action == rules.FASTER or action == rules.SLOWER:
        idx = rules.speed_to_index(v) + (1 if action == rules.FASTER else -1)
        idx = min(max(idx, 0), rules.SPEED_LEVELS.shape[0] - 1)
        return _followed_lane(target_lane, x, y), idx, rules.SPEED_LEVELS[idx]
    tl = _followed_lane(target_lane, x, y)
    if action == rules.LANE_LEFT or action == rules.LANE_RIGHT:
        side = road.LANE_SIDE[tl, 0 if action == rules.LANE_LEFT else 1]
        if side >= 0 and road_kernels.is_reachable_from(side, x, y):
            tl = side
    return tl, speed_index, target_speed


@njit(cache=True)
def apply_meta_action(f, k, i, action):
    """A CAV's high-level action, applied once per policy step (MDPVehicle.act)."""
    k[TLANE, i], k[SIDX, i], f[TSPEED, i] = _meta_action(action, f[X, i], f[Y, i], f[V, i], k[TLANE, i],
                                                         k[SIDX, i], f[TSPEED, i])


@njit(cache=True)
def _mobil(f, k, n, ego, lane):
    new_pre, new_fol = neighbour_vehicles(f, n, ego, lane)
    new_fol_a = idm_acceleration(f, k, new_fol, new_pre)
    new_fol_pred_a = idm_acceleration(f, k, new_fol, ego)
    if new_fol_pred_a < -LANE_CHANGE_MAX_BRAKING_IMPOSED:
        return False
    old_pre, old_fol = neighbour_vehicles(f, n, ego, k[LANE, ego])
    self_pred_a = idm_acceleration(f, k, ego, new_pre)
    self_a = idm_acceleration(f, k, ego, old_pre)
    old_fol_a = idm_acceleration(f, k, old_fol, ego)
    old_fol_pred_a = idm_acceleration(f, k, old_fol, old_pre)
    jerk = self_pred_a - self_a + POLITENESS * (new_fol_pred_a - new_fol_a + old_fol_pred_a - old_fol_a)
    return not jerk < LANE_CHANGE_MIN_ACC_GAIN


@njit(cache=True)
def mobil_accepts(f, k, n, ego, lane):
    """MOBIL's decision for ``ego`` to move to ``lane`` (the rule the HDVs change lanes by, highway-env's
    ``IDMVehicle.mobil``): the new follower need not brake harder than the limit, and ego's acceleration gain
    plus the politeness-weighted change of its old and new followers' exceeds the threshold."""
    return _mobil(f, k, n, ego, lane)


@njit(cache=True)
def _lane_policy_active(lane, target_lane, timer):
    """Whether ``_change_lane_policy`` does anything: a lane change under way, or the MOBIL timer due
    (otherwise it returns at once, so callers may skip it)."""
    return lane != target_lane or LANE_CHANGE_DELAY < timer


@njit(cache=True)
def _change_lane_policy(f, k, n, i):
    lane, tl = k[LANE, i], k[TLANE, i]
    if lane != tl:
        # abort if another vehicle not yet on the target lane also heads for it, close ahead
        if road.LANE_ROAD[lane] == road.LANE_ROAD[tl]:
            for j in range(n):
                if j != i and k[LANE, j] != tl and k[TLANE, j] == tl:
                    d = lane_distance_to(f, k, i, j)
                    if 0 < d < desired_gap(f, i, j):
                        k[TLANE, i] = lane
                        break
        return
    if not LANE_CHANGE_DELAY < f[TIMER, i]:
        return
    f[TIMER, i] = 0.0
    for side in range(2):
        cand = road.LANE_SIDE[lane, side]
        if cand < 0 or not road_kernels.is_reachable_from(cand, f[X, i], f[Y, i]):
            continue
        if _mobil(f, k, n, i, cand):
            k[TLANE, i] = cand


@njit(cache=True)
def _hdv_acceleration(v, target_speed, h, front, s_ego, s_front, front_speed, front_heading):
    """``idm_acceleration(f, k, i, front)`` on scalars, from the leader search on the HDV's own lane
    (``_neighbours``: s_front - s_ego is the lane distance; the front's speed and heading are read only
    for a vehicle, as in ``_front_velocity``)."""
    if front == NONE:
        return _idm(v, target_speed, h, False, 0.0, 0.0, 0.0)
    fvx, fvy = (0.0, 0.0) if front == OBSTACLE else _velocity(front_speed, front_heading)
    return _idm(v, target_speed, h, True, s_front - s_ego, fvx, fvy)


# One vehicle's low-level command and bicycle step.  ``act`` / ``integrate`` loop over them; the safety
# supervisor's incremental predictions call them for the vehicles a changed action can reach.
@njit(cache=True, inline="always")
def cav_command(f, i, target_lane):
    """A CAV's low-level command (the P controllers) toward ``target_lane`` and its target speed."""
    f[STEER, i] = _clip(_steering(target_lane, f[X, i], f[Y, i], f[V, i], f[H, i]), -MAX_STEERING_ANGLE,
                        MAX_STEERING_ANGLE)
    f[ACC, i] = KP_A * (f[TSPEED, i] - f[V, i])


@njit(cache=True, inline="always")
def hdv_command(f, k, n, i, steer_lane, gain):
    """An HDV's low-level command: steering toward ``steer_lane``, IDM behind the front vehicle (or the
    obstacle) on its current lane; each times its ``gain`` factor, then clipped (reads positions only)."""
    front, _, s_ego, s_front = _neighbours(f, n, i, k[LANE, i])
    steer = _clip(_steering(steer_lane, f[X, i], f[Y, i], f[V, i], f[H, i]), -MAX_STEERING_ANGLE,
                  MAX_STEERING_ANGLE)
    f[STEER, i] = _clip(steer * gain[1, i], -MAX_STEERING_ANGLE, MAX_STEERING_ANGLE)
    fv, fh = (f[V, front], f[H, front]) if front >= 0 else (0.0, 0.0)
    acc = _hdv_acceleration(f[V, i], f[TSPEED, i], f[H, i], front, s_ego, s_front, fv, fh)
    f[ACC, i] = _clip(acc * gain[0, i], -ACC_MAX, ACC_MAX)


@njit(cache=True, inline="always")
def act_one(f, k, n, i, gain):
    """``act`` for vehicle i alone: reads the others' state, writes only its own TLANE, TIMER, STEER, ACC."""
    if k[CAV, i]:
        tl = _followed_lane(k[TLANE, i], f[X, i], f[Y, i])  # follow_road
        k[TLANE, i] = tl
        cav_command(f, i, tl)
    else:
        if k[CRASHED, i]:
            return
        k[TLANE, i] = _followed_lane(k[TLANE, i], f[X, i], f[Y, i])  # follow_road
        if _lane_policy_active(k[LANE, i], k[TLANE, i], f[TIMER, i]):
            _change_lane_policy(f, k, n, i)  # changes TLANE and TIMER only: the front search may follow it
        hdv_command(f, k, n, i, k[TLANE, i], gain)


@njit(cache=True, inline="always")
def bicycle_one(f, k, i, dt):
    """The kinematic bicycle step of vehicle i from its STEER / ACC command (a crashed vehicle brakes with
    -v, the speed clamp at MAX_SPEED), without the lane-index update (``integrate_one`` adds it; the legacy
    supervisor's predictor keeps the lane index frozen, reference-code.md §6.4)."""
    steer, acc, v = f[STEER, i], f[ACC, i], f[V, i]
    if k[CRASHED, i]:
        steer, acc = 0.0, -1.0 * v
    if v > MAX_SPEED:
        acc = min(acc, 1.0 * (MAX_SPEED - v))
    elif v < -MAX_SPEED:
        acc = max(acc, 1.0 * (MAX_SPEED - v))  # sic, as in the fork
    beta = np.arctan(1 / 2 * np.tan(steer))
    h = f[H, i]
    f[X, i] += v * np.cos(h + beta) * dt
    f[Y, i] += v * np.sin(h + beta) * dt
    f[H, i] = h + v * np.sin(beta) / (rules.LENGTH / 2) * dt
    f[V, i] = v + acc * dt


@njit(cache=True, inline="always")
def integrate_one(f, k, i, dt):
    """``integrate`` for vehicle i alone (own state only)."""
    if not k[CAV, i]:
        f[TIMER, i] += dt
    bicycle_one(f, k, i, dt)
    k[LANE, i] = road_kernels.closest_lane(f[X, i], f[Y, i], f[H, i], road.LANE_NET[k[LANE, i]])


@njit(cache=True, inline="always")
def act(f, k, n, gain):
    """Low-level commands of every vehicle, in vehicle order (later vehicles see earlier vehicles'
    updated target lanes, as in highway-env's ``Road.act``)."""
    for i in range(n):
        act_one(f, k, n, i, gain)


@njit(cache=True, inline="always")
def integrate(f, k, n, dt):
    """Kinematic bicycle step of every vehicle, then its lane index (``Vehicle.step``)."""
    for i in range(n):
        integrate_one(f, k, i, dt)


@njit(cache=True, inline="always")
def road_of(k):
    """The road id of a scene (every vehicle is on one road: read off the first one's lane)."""
    return road.LANE_NET[k[LANE, 0]]


@njit(cache=True)
def substep(f, k, n, gain):
    act(f, k, n, gain)
    integrate(f, k, n, DT)
    rules.resolve_collisions(f[X], f[Y], f[H], f[V], k[CRASHED], n, road_of(k))


@njit(cache=True)
def valid_actions(actions):
    """Every entry a meta-action code (0..4)."""
    for a in actions:
        if a < 0 or a >= rules.N_ACTIONS:
            return False
    return True


@njit(cache=True)
def cav_crashed(k, n_cav):
    for i in range(n_cav):
        if k[CRASHED, i]:
            return True
    return False


@njit(cache=True)
def policy_step(f, k, n, n_cav, actions, stop_on_time, gain):
    """One policy step: meta-actions, then 3 sub-steps, stopping after a sub-step with a crashed CAV or
    after the first one when ``stop_on_time`` (the fork's early break).  Returns sub-steps run."""
    for i in range(n_cav):  # apply_meta_action(f, k, i, actions[i])
        k[TLANE, i], k[SIDX, i], f[TSPEED, i] = _meta_action(actions[i], f[X, i], f[Y, i], f[V, i], k[TLANE, i],
                                                             k[SIDX, i], f[TSPEED, i])
    for s in range(SUBSTEPS):
        substep(f, k, n, gain)
        if cav_crashed(k, n_cav) or stop_on_time:
            return s + 1
    return SUBSTEPS


# --- continuous commands (the MPC benchmark) --------------------------------------------------------
# A CAV may instead be driven by a continuous (acceleration, steering) command, held over the 3 sub-steps
# of a policy step.  The limits are the vehicle's: the steering clip of the CAV controller and the only
# acceleration bound the scenario's vehicles have (the IDM command clip, ACC_MAX).
COMMAND_ACC_MAX = ACC_MAX
COMMAND_STEER_MAX = MAX_STEERING_ANGLE


@njit(cache=True, inline="always")
def command_one(f, k, i, acc, steer):
    """CAV i takes a continuous command in place of its P controllers (clipped to the vehicle's limits).
    Its target lane is set to its current lane: a commanded CAV announces no lane change (HDVs' MOBIL
    abort rule reads the target lanes of the others)."""
    k[TLANE, i] = k[LANE, i]
    f[STEER, i] = _clip(steer, -COMMAND_STEER_MAX, COMMAND_STEER_MAX)
    f[ACC, i] = _clip(acc, -COMMAND_ACC_MAX, COMMAND_ACC_MAX)


@njit(cache=True)
def substep_commands(f, k, n, n_cav, acc, steer, gain, collide):
    """``substep`` with the CAVs on commands (acc[i], steer[i]); the HDVs act as always, in vehicle order.
    ``collide`` False skips the collision rule (predictions of intent, not of crashes)."""
    for i in range(n):
        if i < n_cav:
            command_one(f, k, i, acc[i], steer[i])
        else:
            act_one(f, k, n, i, gain)
    integrate(f, k, n, DT)
    if collide:
        rules.resolve_collisions(f[X], f[Y], f[H], f[V], k[CRASHED], n, road_of(k))


@njit(cache=True)
def policy_step_commands(f, k, n, n_cav, acc, steer, stop_on_time, gain):
    """``policy_step`` with every CAV on a continuous command held over the sub-steps (same early stops).
    Returns sub-steps run."""
    for s in range(SUBSTEPS):
        substep_commands(f, k, n, n_cav, acc, steer, gain, True)
        if cav_crashed(k, n_cav) or stop_on_time:
            return s + 1
    return SUBSTEPS


@njit(cache=True)
def place(f, k, lane, s, speed, target_speed, is_cav):
    """Put vehicles on lanes at longitudinal s, heading along the lane (CAVs first)."""
    n = lane.shape[0]
    f[:, :] = 0.0
    k[:, :] = 0
    for i in range(n):
        x, y = road_kernels.lane_position(lane[i], s[i], 0.0)
        f[X, i], f[Y, i] = x, y
        f[H, i] = road_kernels.heading_at(lane[i], s[i])
        f[V, i] = speed[i]
        k[LANE, i] = road_kernels.closest_lane(x, y, f[H, i], road.LANE_NET[lane[i]])
        k[TLANE, i] = k[LANE, i]
        k[CAV, i] = is_cav[i]
        if is_cav[i]:
            idx = rules.speed_to_index(target_speed[i])
            k[SIDX, i] = idx
            f[TSPEED, i] = rules.SPEED_LEVELS[idx]
        else:
            k[SIDX, i] = -1
            f[TSPEED, i] = target_speed[i]
            f[TIMER, i] = ((x + y) * np.pi) % LANE_CHANGE_DELAY
