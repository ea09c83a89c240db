"""The reach bound: an ego no vehicle can reach keeps its proposal without a prediction, as the full
prediction decides; the bound holds on every predicted trajectory; the random draws do not depend on it."""

from __future__ import annotations

import numpy as np
import pytest

from repro.envs import make_env
from repro.safety import draw_noise
from repro.safety import supervisor as S
from repro.sim import Scene, VehicleSpec
from repro.sim import dynamics as dyn
from repro.sim.rules import FASTER, IDLE, SLOWER

AB0, BC1, JK0 = ("a", "b", 0), ("b", "c", 1), ("j", "k", 0)


def _fast_and_full(st, proposed, last, tn, sigma, gain, ws):
    """(decisions, conflicts) of the fast path, which CAVs the bound cleared, and (decisions, conflicts) of
    the full prediction of every candidate (report mode: no shortcut at all)."""
    nc = st.n_cav
    S.run_kernel(st, proposed, last, tn, sigma, gain, ws)
    fast, bound = ws.out_i[[S.R_EXEC, S.R_CONFLICT], :nc].copy(), ws.out_i[S.R_BOUND, :nc].copy()
    S.run_kernel(st, proposed, last, tn, sigma, gain, ws, full=True)
    return fast, bound, ws.out_i[[S.R_EXEC, S.R_CONFLICT], :nc].copy()


def _state(vehicles, tn=3):
    env = make_env("hard", backend="fast", tn=tn, seed=0)
    env.reset(scene=Scene(tuple(vehicles)))
    return env, env.traffic_state()


@pytest.mark.parametrize("tn", [3, 8, 14])
def test_bounded_egos_decide_as_the_full_prediction(states, tn):
    """Over seeded episodes of every density: the fast path (bound included) takes the full prediction's
    decisions; a bounded ego's proposal is safe in the full prediction and stands."""
    rng = np.random.default_rng(21)
    ws = S.Workspace(12, 6)
    bounded = 0
    for mode in ("easy", "medium", "hard"):
        for st, a, last in states(mode, 120, tn, seed=4):
            sigma, gain = draw_noise(rng, st.n_cav, st.n, st.f.shape[1])
            fast, bound, full = _fast_and_full(st, a, last, tn, sigma, gain, ws)
            np.testing.assert_array_equal(fast, full)
            cleared = bound == 1
            assert (full[1][cleared] == -1).all() and (full[0][cleared] == a[cleared]).all()
            bounded += int(cleared.sum())
    if tn == 3:
        assert bounded > 0  # the shortcut was taken (sparse scenes at a short horizon)


def test_reach_bounds_hold_on_every_predicted_trajectory(states):
    """No vehicle of any predicted candidate trajectory gets farther from its start than its reach."""
    rng = np.random.default_rng(5)
    checked = 0
    for mode, tn in (("easy", 3), ("medium", 8), ("hard", 8), ("hard", 14)):
        for st, a, last in states(mode, 40, tn, seed=6):
            sigma, gain = draw_noise(rng, st.n_cav, st.n, st.f.shape[1])
            reach = np.zeros(st.f.shape[1])
            assert S.reach_bounds(st.f, st.k, st.n, 3 * tn, gain, reach)
            _, rep = S.decide(st, a, last, tn, sigma, gain, report=True)
            traj = rep.trajectories  # (n_cav, 5, 3 tn + 1, n, 2), NaN where not predicted
            moved = np.sqrt(((traj - traj[:, :, :1]) ** 2).sum(-1))  # distance from the start
            predicted = ~np.isnan(moved)
            assert (moved[predicted] <= np.broadcast_to(reach[: st.n], moved.shape)[predicted]).all()
            checked += int(predicted.sum())
    assert checked > 0


def test_isolated_cavs_are_bounded(scene_env):
    # two CAVs 150 m apart on the main road, far from the obstacle: 3 policy steps cannot bring them together
    env = scene_env([VehicleSpec("cav", AB0, 20.0, 25.0), VehicleSpec("cav", AB0, 170.0, 25.0)], tn=3)
    st = env.traffic_state()
    sigma, gain = draw_noise(np.random.default_rng(0), st.n_cav, st.n, st.f.shape[1])
    for proposed in ([IDLE, FASTER], [SLOWER, IDLE]):
        p = np.array(proposed)
        fast, bound, full = _fast_and_full(st, p, np.full(2, IDLE), 3, sigma, gain, S.Workspace(12, 6))
        assert bound.tolist() == [1, 1]
        assert fast.tolist() == full.tolist() == [proposed, [-1, -1]]


def test_a_vehicle_within_reach_keeps_the_prediction(scene_env):
    # an HDV 30 m behind the second CAV: that CAV is predicted, the isolated one is not
    env = scene_env([VehicleSpec("cav", AB0, 20.0, 25.0), VehicleSpec("cav", AB0, 170.0, 25.0),
                     VehicleSpec("hdv", AB0, 140.0, 25.0)], tn=3)
    st = env.traffic_state()
    sigma, gain = draw_noise(np.random.default_rng(0), st.n_cav, st.n, st.f.shape[1])
    fast, bound, full = _fast_and_full(st, np.array([IDLE, IDLE]), np.full(2, IDLE), 3, sigma, gain,
                                       S.Workspace(12, 6))
    assert bound.tolist() == [1, 0]
    assert fast.tolist() == full.tolist()
    # the obstacle counts too: a CAV 12 m before it, alone on the road, is predicted (and in conflict)
    env = scene_env([VehicleSpec("cav", BC1, 88.0, 25.0)], tn=3)
    st = env.traffic_state()
    fast, bound, full = _fast_and_full(st, np.array([IDLE]), np.array([IDLE]), 3, sigma[:1], np.ones((2, 12)),
                                       S.Workspace(12, 6))
    assert bound.tolist() == [0] and fast.tolist() == full.tolist() and full[1, 0] > 0


def test_a_crashed_ego_needs_no_prediction(scene_env):
    env = scene_env([VehicleSpec("cav", AB0, 100.0, 25.0), VehicleSpec("hdv", AB0, 103.0, 10.0)], tn=8)
    st = env.traffic_state()
    st.k[dyn.CRASHED, :2] = 1  # both already crashed (a state an episode never hands over; the rule holds)
    sigma, gain = draw_noise(np.random.default_rng(1), 1, 2, st.f.shape[1])
    fast, bound, full = _fast_and_full(st, np.array([FASTER]), np.array([IDLE]), 8, sigma, gain, S.Workspace(12, 6))
    assert bound.tolist() == [1] and fast.tolist() == full.tolist() == [[FASTER], [-1]]


def test_the_bound_is_off_outside_its_proven_speed_range():
    _, st = _state([VehicleSpec("cav", AB0, 20.0, 25.0), VehicleSpec("hdv", JK0, 20.0, 25.0)])
    reach = np.zeros(st.f.shape[1])
    gain = np.ones((2, st.f.shape[1]))
    assert S.reach_bounds(st.f, st.k, st.n, 9, gain, reach)
    # exact values: the CAV at most at its next speed level's 30 m/s, the HDV at 25 + 3 t (IDM <= 3 m/s^2)
    assert reach[0] == pytest.approx(30.0 * 9 / 15, rel=1e-12)
    assert reach[1] == pytest.approx(sum(25.0 + 3.0 * m / 15 for m in range(9)) / 15, rel=1e-12)
    st.f[dyn.V, 1] = 39.0  # the HDV could reach the speed clamp of the dynamics within the horizon
    assert not S.reach_bounds(st.f, st.k, st.n, 9, gain, reach)
    st.f[dyn.V, 1] = 25.0
    st.f[dyn.V, 0] = 41.0  # a CAV above the clamp
    assert not S.reach_bounds(st.f, st.k, st.n, 9, gain, reach)


@pytest.mark.parametrize("mode,tn", [("easy", 3), ("medium", 6), ("hard", 8)])
def test_env_draws_and_decisions_equal_the_full_prediction(monkeypatch, mode, tn):
    """Seeded supervised episodes: the env's fast path and a supervisor predicting every candidate in full
    take the same decisions from the same draws; the generator states stay equal step by step."""

    def full_step(env, proposed):
        state = env.traffic_state()
        sigma, gain = draw_noise(env.rng, state.n_cav, state.n, state.f.shape[1])
        executed, _ = S.decide(state, proposed, env.last_executed, env.tn, sigma, gain, report=True)
        return executed, 0.0

    fast_env = make_env(mode, backend="fast", tn=tn)
    full_env = make_env(mode, backend="fast", tn=tn)
    monkeypatch.setattr(full_env.supervisor, "step", full_step)
    for seed in range(6):
        _, info = fast_env.reset(seed=seed)
        full_env.reset(seed=seed)
        rng = np.random.default_rng([seed, 3])
        while True:
            a = np.array([rng.choice(np.flatnonzero(r)) for r in info["action_mask"]])
            obs, rew, term, _, info = fast_env.step(a)
            obs2, rew2, term2, _, info2 = full_env.step(a)
            np.testing.assert_array_equal(info["executed_actions"], info2["executed_actions"])
            np.testing.assert_array_equal(obs, obs2)
            np.testing.assert_array_equal(rew, rew2)
            assert fast_env.rng.bit_generator.state == full_env.rng.bit_generator.state
            assert term == term2
            if term:
                break
