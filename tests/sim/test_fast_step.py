"""The fast backend's single-env step: one kernel call into the env's buffers.  ``advance`` (no info dict)
and ``step`` make the same transition; ``step``'s info has the highway backend's keys and types, and what
it returns is the caller's (later steps do not overwrite it)."""

from __future__ import annotations

import numpy as np
import pytest

from repro.envs import make_env
from repro.sim import Scene, VehicleSpec
from repro.sim.rules import IDLE, LANE_LEFT

CASES = [("hard", 1, None, "local"), ("hard", 1, 8, "local"), ("easy", 1, 3, "global"), ("medium", 2, None, "local"),
         ("hard", 2, 6, "global")]


def _policy(seed):
    rng = np.random.default_rng([seed, 17])
    return lambda mask: np.array([rng.choice(np.flatnonzero(r)) for r in mask])


@pytest.mark.parametrize("mode,lanes,tn,reward", CASES)
def test_advance_equals_step(mode, lanes, tn, reward):
    env_s = make_env(mode, backend="fast", lanes=lanes, tn=tn, reward=reward)
    env_a = make_env(mode, backend="fast", lanes=lanes, tn=tn, reward=reward)
    for seed in range(8):
        obs_s, info = env_s.reset(seed=seed)
        obs_a, info_a = env_a.reset(seed=seed)
        np.testing.assert_array_equal(obs_s, obs_a)
        mask, act = info["action_mask"], _policy(seed)
        while True:
            a = act(mask)
            obs_s, rew_s, term_s, trunc, info = env_s.step(a)
            r = env_a.advance(a)
            assert not trunc and r.terminated == term_s
            np.testing.assert_array_equal(r.obs, obs_s)
            assert r.obs.dtype == obs_s.dtype == np.float32
            np.testing.assert_array_equal(r.reward, rew_s)
            np.testing.assert_array_equal(r.action_mask, info["action_mask"])
            assert r.global_reward == info["global_reward"]
            np.testing.assert_array_equal(r.speeds, info["speeds"])
            np.testing.assert_array_equal(r.executed, info["executed_actions"])
            if tn is None:
                assert r.interventions is None and "interventions" not in info
            else:
                np.testing.assert_array_equal(r.interventions, info["interventions"])
            crashed, on_main = env_a.cav_flags()
            np.testing.assert_array_equal(crashed, info["crashed"])
            np.testing.assert_array_equal(on_main, info["on_main_road"])
            np.testing.assert_array_equal(env_a.ramp_cav, info["ramp_cav"])
            assert env_s.rng.bit_generator.state == env_a.rng.bit_generator.state
            mask = info["action_mask"]
            if term_s:
                break


def test_step_info_matches_the_highway_backend():
    fast, hw = make_env("medium", backend="fast", tn=3), make_env("medium", backend="highway", tn=3)
    for env in (fast, hw):
        env.reset(seed=3)
    a = np.full(fast.n_cav, IDLE)
    out_f, out_h = fast.step(a), hw.step(a)
    info_f, info_h = out_f[4], out_h[4]
    assert list(info_f) == list(info_h)
    for key, value in info_h.items():
        got = info_f[key]
        assert type(got) is type(value), key
        if isinstance(value, np.ndarray):
            assert got.dtype == value.dtype and got.shape == value.shape, key
    for f, h in zip(out_f[:4], out_h[:4], strict=True):
        assert type(f) is type(h)
    assert out_f[0].dtype == out_h[0].dtype and out_f[1].dtype == out_h[1].dtype


def test_returned_arrays_are_not_overwritten_by_later_steps():
    env = make_env("hard", backend="fast", reward="local")
    obs0, info0 = env.reset(seed=1)
    kept = [(obs0, None, info0)]
    for _ in range(5):
        obs, rew, term, _, info = env.step(np.full(env.n_cav, IDLE))
        kept.append((obs, rew, info))
        if term:
            break
    snapshot = [(o.copy(), None if r is None else r.copy(), {k: np.copy(v) for k, v in i.items()}) for o, r, i in kept]
    env.step(np.full(env.n_cav, IDLE))
    env.reset(seed=2)
    for (o, r, i), (o2, r2, i2) in zip(kept, snapshot, strict=True):
        np.testing.assert_array_equal(o, o2)
        if r is not None:
            np.testing.assert_array_equal(r, r2)
        for k in i:
            np.testing.assert_array_equal(i[k], i2[k])


def test_bigger_hand_built_scenes_fit():
    # more CAVs than the mode samples (6 in hard): the buffers grow with the scene
    cavs = tuple(VehicleSpec("cav", ("a", "b", 0), 10.0 + 30.0 * i, 25.0) for i in range(8))
    env = make_env("hard", backend="fast", tn=3)
    obs, info = env.reset(scene=Scene(cavs))
    assert obs.shape == (8, 5, 5) and info["action_mask"].shape == (8, 5)
    r = env.advance(np.full(8, IDLE))
    assert r.obs.shape == (8, 5, 5) and r.executed.shape == (8,)


def test_invalid_actions_change_nothing():
    env = make_env("hard", backend="fast", tn=8)
    env.reset(seed=0)
    before = (env.state.f.copy(), env.state.k.copy(), env.rng.bit_generator.state, env.steps)
    for bad in (np.full(env.n_cav, 5), np.full(env.n_cav, -1), np.full(env.n_cav + 1, IDLE)):
        with pytest.raises(ValueError):
            env.advance(bad)
        with pytest.raises(ValueError):
            env.step(bad)
    np.testing.assert_array_equal(env.state.f, before[0])
    np.testing.assert_array_equal(env.state.k, before[1])
    assert env.rng.bit_generator.state == before[2] and env.steps == before[3]
    # a masked meta-action is valid input (the dynamics ignore an impossible lane change)
    env.advance(np.full(env.n_cav, LANE_LEFT))
