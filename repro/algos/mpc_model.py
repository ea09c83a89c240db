"""The MPC benchmark's model pieces: road geometry and costs as CasADi expressions, the per-CAV NLP, and the
prediction of the other vehicles with the simulator's own dynamics.

Small pure functions (each one formula of docs/mpc.md) compose the NLP of :func:`build_solver`; the
CasADi import is local to this module, which only :mod:`repro.algos.mpc`'s controller loads.

Coordinates are the simulator's world metres (y points "down": the ramp has larger y).  The ego model is
the simulator's kinematic bicycle with the same explicit Euler sub-steps (3 x 1/15 s per 0.2 s control
interval), so for a CAV on a continuous command the MPC's own state prediction is exact; what it cannot
know exactly is the others' future (see :func:`predict_others`).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from numba import njit

from repro.sim import dynamics as dyn
from repro.sim import road, rules

HALF_LENGTH = rules.LENGTH / 2
HALF_WIDTH = rules.WIDTH / 2
SINE_START = road.ENDS[0]  # 220: the ramp's sine lane starts
SINE_AMPLITUDE = road.LANES[road.KB0].amplitude  # 3.25
SINE_BASE_Y = road.RAMP_Y - SINE_AMPLITUDE  # 7.25
MERGE_Y = road.LANES[road.BC1].start[1]  # 4: the merge section's centre line
# Last x of a vehicle centre on the merge section: the obstacle's rear face minus half a vehicle length.
MERGE_LANE_END = road.MERGE_END - road.OBSTACLE_LENGTH / 2 - HALF_LENGTH
FAR = -1.0e4  # x of an unused "other vehicle" slot: its collision cost underflows to 0


# --- road geometry (CasADi expressions of the ego's x) ---------------------------------------------------
def ramp_centre_y(x):
    """Centre line of the ramp as a function of x: straight j-k at y = 10.5, the sine lane k-b
    (y = 7.25 + 3.25 cos(pi (x - 220) / 100)) and the merge section at y = 4."""
    sine = SINE_BASE_Y + SINE_AMPLITUDE * ca.cos(math.pi * (x - SINE_START) / road.ENDS[1])
    return ca.if_else(x < SINE_START, road.RAMP_Y, ca.if_else(x < road.MERGE_START, sine, MERGE_Y))


def cosine_blend(x, x0, length, y0, y1):
    """y0 before x0, y1 after x0 + length, a half-cosine in between (C1: zero slope at both ends)."""
    u = ca.fmin(ca.fmax((x - x0) / length, 0.0), 1.0)
    return y0 + (y1 - y0) * (1 - ca.cos(math.pi * u)) / 2


def nominal_path_y(x, ramp, merge_length):
    """Nominal path (Cao et al. 2015 Eq. 3, our geometry): a main-road CAV keeps the main lane centre y = 0;
    a ramp CAV follows the ramp's centre line to the merge entrance (x = 320), then a half-cosine from the
    merge lane (y = 4) into the main lane over ``merge_length`` metres."""
    ramp_path = ca.if_else(x < road.MERGE_START, ramp_centre_y(x),
                           cosine_blend(x, road.MERGE_START, merge_length, MERGE_Y, 0.0))
    return ramp * ramp_path


def nominal_heading(x, ramp, merge_length):
    """Heading of the nominal path, atan(dy_ref/dx), from the derivatives of its pieces."""
    w = math.pi / road.ENDS[1]
    sine_slope = -SINE_AMPLITUDE * w * ca.sin(w * (x - SINE_START))
    u = ca.fmin(ca.fmax((x - road.MERGE_START) / merge_length, 0.0), 1.0)
    blend_slope = -MERGE_Y * math.pi / (2 * merge_length) * ca.sin(math.pi * u)
    slope = ca.if_else(x < SINE_START, 0.0, ca.if_else(x < road.MERGE_START, sine_slope, blend_slope))
    return ramp * ca.atan(slope)


def road_bounds_y(x, ramp, end_softness):
    """(y_lo, y_hi) of a vehicle centre (Cao et al. 2015 Eqs. 13-14, our geometry; the vehicle's half
    width is inside).  Main road: the main lane (|y| <= 1).  Ramp CAV: its ramp lane before x = 320, then
    the main lane and the merge lane together (-1 <= y <= 5) up to the merge lane's end, where the upper
    bound falls back to the main lane through a logistic step of width ``end_softness`` m (smooth in x,
    so the optimiser feels the end of the lane coming)."""
    main_hi = road.LANE_WIDTH / 2 - HALF_WIDTH
    merge_hi = MERGE_Y + road.LANE_WIDTH / 2 - HALF_WIDTH
    ramp_c = ramp_centre_y(x)
    open_hi = main_hi + (merge_hi - main_hi) / (1 + ca.exp((x - MERGE_LANE_END) / end_softness))
    lo = ca.if_else(x < road.MERGE_START, ramp_c - main_hi, -main_hi)
    hi = ca.if_else(x < road.MERGE_START, ramp_c + main_hi, open_hi)
    return ramp * lo + (1 - ramp) * (-main_hi), ramp * hi + (1 - ramp) * main_hi


# --- collision avoidance and speed -------------------------------------------------------------------
def ellipse_distance(x, y, v, xo, yo, vo, tau_front, tau_rear, lateral_axis):
    """Squared elliptical distance e = (dx / a_x)^2 + (dy / a_y)^2 to another vehicle.  The longitudinal
    semi-axis is a vehicle length plus a time gap: tau_front x the ego's speed for a vehicle ahead,
    tau_rear x the other's speed for one behind (both branches meet with zero slope at dx = 0)."""
    dx, dy = xo - x, yo - y
    a_x = ca.if_else(dx >= 0, rules.LENGTH + tau_front * ca.fmax(v, 0.0), rules.LENGTH + tau_rear * vo)
    return (dx / a_x) ** 2 + (dy / lateral_axis) ** 2


def collision_potential(e):
    """Collision-avoidance term (Cao et al. 2015 Eq. 8, our shape): exp(-e^2), 1 on top of the other
    vehicle, exp(-1) on the ellipse; a_y = 2 m keeps a vehicle in the adjacent lane (dy = 4, e >= 4) at
    exp(-16), i.e. ignored."""
    return ca.exp(-(e ** 2))


def collision_residual(e):
    """exp(-e^2 / 2): the square root of :func:`collision_potential`, written so that its derivative stays
    finite where the potential underflows to 0."""
    return ca.exp(-(e ** 2) / 2)


# --- the ego model -----------------------------------------------------------------------------------------
def bicycle_step(state, acc, steer, dt):
    """One explicit Euler step of the simulator's kinematic bicycle (dynamics.integrate_one): position and
    heading move with the old speed; the slip angle is atan(tan(steer) / 2)."""
    x, y, h, v = state[0], state[1], state[2], state[3]
    beta = ca.atan(0.5 * ca.tan(steer))
    return ca.vertcat(x + v * ca.cos(h + beta) * dt, y + v * ca.sin(h + beta) * dt,
                      h + v * ca.sin(beta) / HALF_LENGTH * dt, v + acc * dt)


def control_interval(state, acc, steer):
    """One 0.2 s control interval: the command held over the simulator's 3 sub-steps of 1/15 s."""
    for _ in range(dyn.SUBSTEPS):
        state = bicycle_step(state, acc, steer, dyn.DT)
    return state


# --- the NLP -------------------------------------------------------------------------------------------------
def parameter_size(horizon: int, slots: int) -> int:
    """Length of the NLP parameter vector (see :func:`pack_parameters`)."""
    return 4 + 2 + 2 + 3 * slots * horizon


def pack_parameters(state0, prev_command, ramp, v_des, others_x, others_y, others_v) -> np.ndarray:
    """[x, y, heading, speed, previous acc, previous steer, ramp flag, v_des, others' x (slots x horizon),
    y, v], the others' arrays in row-major order."""
    return np.concatenate([np.asarray(state0, float), np.asarray(prev_command, float), [float(ramp), float(v_des)],
                           np.ravel(others_x), np.ravel(others_y), np.ravel(others_v)])


def cost_residuals(cfg, slots: int, w, p):
    """The cost as a vector of residuals r (cost = r . r, every term a square), single shooting over
    ``cfg.horizon`` intervals from the parameters p, and the predicted speeds (for the constraint v >= 0).

    Per node k = 1..N at the predicted state: sqrt(w_speed) (v - v_des), sqrt(w_path) (y - y_ref(x)),
    sqrt(w_heading) (heading - heading_ref(x)), sqrt(w_boundary) x the distance outside [y_lo, y_hi] (two
    one-sided terms), sqrt(w_collision) exp(-e^2 / 2) per other vehicle; per interval: sqrt(w_acc) acc,
    sqrt(w_steer) steer and the rates against the previous interval (the first against the previous
    command)."""
    n_h = cfg.horizon
    state = p[0:4]
    prev_acc, prev_steer, ramp, v_des = p[4], p[5], p[6], p[7]
    base = 8
    ox = ca.reshape(p[base:base + slots * n_h], n_h, slots).T  # (slots, N), row-major input
    oy = ca.reshape(p[base + slots * n_h:base + 2 * slots * n_h], n_h, slots).T
    ov = ca.reshape(p[base + 2 * slots * n_h:base + 3 * slots * n_h], n_h, slots).T
    res, speeds = [], []
    for t in range(n_h):
        acc, steer = w[2 * t], w[2 * t + 1]
        state = control_interval(state, acc, steer)
        x, y, h, v = state[0], state[1], state[2], state[3]
        speeds.append(v)
        lo, hi = road_bounds_y(x, ramp, cfg.end_softness)
        res += [math.sqrt(cfg.w_speed) * (v - v_des),
                math.sqrt(cfg.w_path) * (y - nominal_path_y(x, ramp, cfg.merge_length)),
                math.sqrt(cfg.w_heading) * (h - nominal_heading(x, ramp, cfg.merge_length)),
                math.sqrt(cfg.w_boundary) * ca.fmax(lo - y, 0.0), math.sqrt(cfg.w_boundary) * ca.fmax(y - hi, 0.0)]
        for j in range(slots):
            e = ellipse_distance(x, y, v, ox[j, t], oy[j, t], ov[j, t], cfg.tau_front, cfg.tau_rear,
                                 cfg.lateral_axis)
            res.append(math.sqrt(cfg.w_collision) * collision_residual(e))
        last_acc, last_steer = (prev_acc, prev_steer) if t == 0 else (w[2 * t - 2], w[2 * t - 1])
        res += [math.sqrt(cfg.w_acc) * acc, math.sqrt(cfg.w_steer) * steer,
                math.sqrt(cfg.w_acc_rate) * (acc - last_acc), math.sqrt(cfg.w_steer_rate) * (steer - last_steer)]
    return ca.vertcat(*res), ca.vertcat(*speeds)


def build_solver(cfg, slots: int):
    """The per-CAV NLP as a CasADi ``nlpsol`` (IPOPT), single shooting over ``cfg.horizon`` intervals.

    Decision variables: w = [acc_0, steer_0, ..., acc_{N-1}, steer_{N-1}] with hard bounds
    ``acc_min <= acc <= acc_max``, ``|steer| <= steer_max``.  Constraints: speed >= 0 at every node.
    Cost: r(w) . r(w) of :func:`cost_residuals`.  Hessian: Gauss-Newton, 2 J^T J (J = dr/dw) by default:
    always positive semi-definite, where the exact Hessian of the collision potential has eigenvalues
    near -1e6 along the steering (a late lateral offset is very sensitive to early steering), which makes
    IPOPT regularise into tiny steps."""
    w = ca.SX.sym("w", 2 * cfg.horizon)
    p = ca.SX.sym("p", parameter_size(cfg.horizon, slots))
    r, speeds = cost_residuals(cfg, slots, w, p)
    nlp = {"x": w, "p": p, "f": ca.dot(r, r), "g": speeds}
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": cfg.max_iter,
            "ipopt.tol": cfg.tol, "ipopt.acceptable_tol": cfg.acceptable_tol, "ipopt.acceptable_iter": 3}
    if cfg.hessian == "gauss-newton":
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", speeds.shape[0])
        jac = ca.jacobian(r, w)
        opts["hess_lag"] = ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [ca.triu(2 * lam_f * (jac.T @ jac))],
                                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    else:
        opts["ipopt.hessian_approximation"] = cfg.hessian
    solver = ca.nlpsol("mpc", "ipopt", nlp, opts)
    lbw = np.tile([cfg.acc_min, -cfg.steer_max], cfg.horizon)
    ubw = np.tile([cfg.acc_max, cfg.steer_max], cfg.horizon)
    return solver, lbw, ubw


# --- prediction of the other vehicles --------------------------------------------------------------------------
@njit(cache=True)
def predict_others(f0, k0, n, n_cav, acc_plan, steer_plan, gain, out_x, out_y, out_v):
    """Roll a copy of the scene forward ``acc_plan.shape[1]`` policy steps with the simulator's own dynamics:
    HDVs by IDM + MOBIL (re-evaluated every sub-step, accelerations and steering scaled by ``gain``), CAV i on
    its planned commands (acc_plan[i, t], steer_plan[i, t]).  No collision rule: this predicts intent.
    Writes every vehicle's x, y, speed at the end of each step into out_* (n, N)."""
    f = f0.copy()
    k = k0.copy()
    acc = np.empty(n_cav)
    steer = np.empty(n_cav)
    for t in range(acc_plan.shape[1]):
        for i in range(n_cav):
            acc[i] = acc_plan[i, t]
            steer[i] = steer_plan[i, t]
        for _ in range(dyn.SUBSTEPS):
            dyn.substep_commands(f, k, n, n_cav, acc, steer, gain, False)
        for i in range(n):
            out_x[i, t] = f[dyn.X, i]
            out_y[i, t] = f[dyn.Y, i]
            out_v[i, t] = f[dyn.V, i]
