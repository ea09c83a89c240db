"""The supervisor on hand-built scenes: exact decisions, priorities, and the env integration."""

from __future__ import annotations

import numpy as np

from repro.envs import make_env
from repro.safety import draw_noise
from repro.safety.supervisor import SIGMA_STD
from repro.sim import VehicleSpec
from repro.sim.rules import FASTER, IDLE, LANE_LEFT, SLOWER

AB0, BC0, BC1 = ("a", "b", 0), ("b", "c", 0), ("b", "c", 1)


def _decide(env, proposed):
    executed, info = env.supervisor.supervise(env, np.asarray(proposed), report=True)
    return executed, info["supervisor_report"]


def test_ramp_cav_heading_for_the_obstacle_merges_when_the_gap_is_free(scene_env):
    env = scene_env([VehicleSpec("cav", BC1, 70.0, 25.0)])  # x = 390, 30 m before the obstacle
    executed, rep = _decide(env, [IDLE])
    assert rep.conflict == [17]  # IDLE reaches the obstacle at sub-step 17 of 24
    assert executed.tolist() == [LANE_LEFT]
    assert rep.candidate_conflict[0, LANE_LEFT] == -1
    assert rep.margins[0, LANE_LEFT] > rep.margins[0, SLOWER]


def test_ramp_cav_heading_for_the_obstacle_slows_when_the_gap_is_taken(scene_env):
    # a main-road vehicle right beside it: merging hits it (early), braking hits the obstacle later
    env = scene_env([VehicleSpec("cav", BC1, 70.0, 25.0), VehicleSpec("hdv", BC0, 70.0, 25.0)])
    executed, rep = _decide(env, [IDLE])
    assert rep.conflict == [17]
    assert executed.tolist() == [SLOWER]
    assert 0 < rep.candidate_conflict[0, LANE_LEFT] < rep.candidate_conflict[0, SLOWER]


def test_cav_closing_on_a_slower_leader_is_slowed(scene_env):
    for proposal in (IDLE, FASTER):
        env = scene_env([VehicleSpec("cav", AB0, 100.0, 25.0), VehicleSpec("hdv", AB0, 120.0, 15.0)])
        executed, rep = _decide(env, [proposal])
        assert rep.conflict[0] is not None
        assert executed.tolist() == [SLOWER]
        assert rep.candidate_conflict[0, SLOWER] == -1


def test_an_invalid_unsafe_proposal_is_replaced_by_a_valid_action(scene_env):
    # LANE_LEFT on a-b-0 is masked (no lane there): the dynamics ignore it, i.e. the CAV keeps going
    env = scene_env([VehicleSpec("cav", AB0, 100.0, 25.0), VehicleSpec("hdv", AB0, 120.0, 15.0)])
    assert not env.action_mask()[0, LANE_LEFT]
    executed, rep = _decide(env, [LANE_LEFT])
    assert rep.conflict[0] is not None
    assert executed.tolist() == [SLOWER]


def test_safe_proposals_stand(scene_env):
    env = scene_env([VehicleSpec("cav", AB0, 100.0, 25.0), VehicleSpec("hdv", AB0, 140.0, 25.0)])
    for proposal in (IDLE, FASTER, SLOWER):
        executed, rep = _decide(env, [proposal])
        assert rep.conflict == [None]
        assert executed.tolist() == [proposal]
        assert not rep.interventions.any()


def test_priority_merge_section_before_main_road(scene_env):
    # same speed, free road ahead of both: equal headway terms; the merge-section CAV goes first
    env = scene_env([VehicleSpec("cav", AB0, 100.0, 25.0), VehicleSpec("cav", BC1, 10.0, 25.0)])
    _, rep = _decide(env, [IDLE, IDLE])
    assert rep.order == [1, 0]
    np.testing.assert_allclose(rep.p_m, [0.0, 0.5])
    np.testing.assert_allclose(rep.p_d, [0.0, 0.1])
    np.testing.assert_allclose(rep.p_h, rep.p_h[0])


def test_priority_nearer_the_merge_end_first(scene_env):
    # rear CAV (x = 340, 20 m/s) sees the front one 50 m ahead; the front one (x = 390, 24 m/s) has a free
    # lane (headway cap 60 m): both headway terms equal -log(50/24), so only p_d separates them
    env = scene_env([VehicleSpec("cav", BC1, 20.0, 20.0), VehicleSpec("cav", BC1, 70.0, 24.0)])
    _, rep = _decide(env, [IDLE, IDLE])
    np.testing.assert_allclose(rep.p_h, -np.log(50 / 24) * np.ones(2), rtol=1e-12)
    np.testing.assert_allclose(rep.p_d, [0.2, 0.7], rtol=1e-12)
    assert rep.order == [1, 0]


def test_priority_smaller_headway_first(scene_env):
    env = scene_env([VehicleSpec("cav", AB0, 20.0, 25.0), VehicleSpec("cav", AB0, 100.0, 25.0),
                     VehicleSpec("hdv", AB0, 115.0, 25.0)])
    _, rep = _decide(env, [IDLE, IDLE])
    np.testing.assert_allclose(rep.p_h, [-np.log(60 / 30), -np.log(15 / 30)])
    assert rep.order == [1, 0]


def test_priority_is_the_sum_of_its_terms_and_a_tiny_noise(states):
    from repro.safety import decide

    rng = np.random.default_rng(3)
    for st, a, last in states("hard", 50, 8):
        sigma, gain = draw_noise(rng, st.n_cav, st.n, st.f.shape[1])
        _, rep = decide(st, a, last, 8, sigma, gain, report=True)
        np.testing.assert_allclose(rep.priority, rep.p_m + rep.p_d + rep.p_h + sigma, rtol=0, atol=1e-12)
        assert rep.order == sorted(range(st.n_cav), key=lambda i: -rep.priority[i])


def test_noise_draw_order():
    n_cav, n = 2, 5
    sigma, gain = draw_noise(np.random.default_rng(7), n_cav, n, 6)
    ref = np.random.default_rng(7)
    np.testing.assert_array_equal(sigma, ref.normal(0.0, SIGMA_STD, n_cav))
    u = ref.uniform(0.95, 1.05, (n - n_cav, 2))  # per HDV: [acceleration, steering]
    np.testing.assert_array_equal(gain[0, n_cav:n], u[:, 0])
    np.testing.assert_array_equal(gain[1, n_cav:n], u[:, 1])
    assert (gain[:, :n_cav] == 1).all() and (gain[:, n:] == 1).all()


def _play(mode, tn, seed, steps=60):
    env = make_env(mode, backend="fast", tn=tn)
    _, info = env.reset(seed=seed)
    rng = np.random.default_rng([seed, 5])
    log = []
    for _ in range(steps):
        a = np.array([rng.choice(np.flatnonzero(r)) for r in info["action_mask"]])
        _, _, term, _, info = env.step(a)
        log.append((a, info["executed_actions"].copy(), env.vehicle_states()))
        if term:
            break
    return env, log


def test_env_integration_and_determinism():
    env1, log1 = _play("hard", 8, 11)
    env2, log2 = _play("hard", 8, 11)
    assert len(log1) == len(log2)
    for (a1, e1, s1), (a2, e2, s2) in zip(log1, log2, strict=True):
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(e1, e2)
        assert s1 == s2
    # the info the learners and the evaluation read
    env = make_env("hard", backend="fast", tn=3)
    _, info = env.reset(seed=2)
    a = np.full(env.n_cav, IDLE)
    _, _, _, _, info = env.step(a)
    assert info["proposed_actions"].tolist() == a.tolist()
    assert info["executed_actions"].dtype == np.int64
    assert info["interventions"].dtype == np.bool_ and info["interventions"].shape == (env.n_cav,)
    np.testing.assert_array_equal(info["interventions"], info["executed_actions"] != info["proposed_actions"])
    assert "supervisor_ms" not in info and env.supervisor_ms > 0.0  # a wall time: an attribute, not in info


def test_without_a_supervisor_nothing_changes():
    env = make_env("hard", backend="fast")  # tn=None
    _, info = env.reset(seed=4)
    rng_state = env.rng.bit_generator.state
    rng = np.random.default_rng(9)
    while True:
        a = np.array([rng.choice(np.flatnonzero(r)) for r in info["action_mask"]])
        _, _, term, _, info = env.step(a)
        np.testing.assert_array_equal(info["executed_actions"], a)
        np.testing.assert_array_equal(info["proposed_actions"], a)
        assert "interventions" not in info and "supervisor_ms" not in info and env.supervisor_ms == 0.0
        if term:
            break
    assert env.rng.bit_generator.state == rng_state  # the supervisor's draws are the only ones per step
