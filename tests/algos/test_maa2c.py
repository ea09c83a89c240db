"""MAA2C: the plain network, unmasked acting and loss, what the env does with invalid actions, the config.
Its runs (determinism, resume, test, curriculum, CLI) are tests/algos/test_trainer.py's."""

import numpy as np
import pytest
import torch

from repro import algorithms, runs
from repro.algos import losses, maa2c
from repro.algos.config import MAA2CConfig
from repro.algos.evaluate import EpisodeBuffer, policy_generator, run_episode
from repro.algos.returns import episode_batch
from repro.envs import make_env as make_run_env
from repro.sim import Scene, make_env, rules
from repro.sim.scene import cav

AB0, BC1, KB0 = ("a", "b", 0), ("b", "c", 1), ("k", "b", 0)


def cfg_(**kw):
    return MAA2CConfig(**{"mode": "easy", "episodes": 24, "eval_every": 8, **kw})


# --- network and acting -----------------------------------------------------------------------------------
def test_plain_shared_trunk_25_128_128():
    net = maa2c.ActorCritic(policy_generator(0, 0))
    shapes = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    assert shapes == {"fc1.weight": (128, 25), "fc1.bias": (128,), "fc2.weight": (128, 128), "fc2.bias": (128,),
                      "actor.weight": (5, 128), "actor.bias": (5,), "critic.weight": (1, 128), "critic.bias": (1,)}
    assert sum(p.numel() for p in net.parameters()) == 25 * 128 + 128 + 128 * 128 + 128 + 128 * 5 + 5 + 128 + 1
    logits, values = net(torch.zeros(3, 5, 5))
    assert logits.shape == (3, 5) and values.shape == (3,)


def test_init_is_seeded_and_leaves_the_global_rng_alone():
    state = torch.random.get_rng_state()
    a, b = (maa2c.ActorCritic(policy_generator(5, 0)).state_dict() for _ in range(2))
    assert torch.equal(torch.random.get_rng_state(), state) and all(torch.equal(a[k], b[k]) for k in a)


def test_numpy_policy_matches_torch_and_ignores_the_mask():
    net = maa2c.ActorCritic(policy_generator(1, 0))
    obs = np.random.default_rng(0).normal(size=(64, 5, 5)).astype(np.float32)
    policy = maa2c.NumpyPolicy(net)
    torch_logits = net(torch.from_numpy(obs))[0].detach().numpy()
    np.testing.assert_allclose(policy.logits(obs), torch_logits, rtol=1e-5, atol=1e-5)
    only_idle = np.zeros((64, 5), bool)
    only_idle[:, rules.IDLE] = True
    u = np.linspace(0, 1, 64, endpoint=False)
    acts = policy.act(obs, only_idle, u)
    assert set(acts.tolist()) == set(range(5))  # every action is sampled, masked or not
    assert np.array_equal(acts, policy.act(obs, np.ones((64, 5), bool), u))


def test_update_is_the_unmasked_a2c_loss():
    cfg = cfg_()
    buf = EpisodeBuffer(3)
    env = make_run_env(cfg.task)
    learner = maa2c.MAA2C(cfg)
    run_episode(env, learner.policy, policy_generator(0, 1), 3, n_cav=3, buffer=buf)
    obs, _, actions, returns = episode_batch(buf, cfg)
    logits, values = learner.net(obs)  # no mask
    expected, _ = losses.a2c_loss(logits, values, actions, returns, cfg.entropy_coef, cfg.value_coef)
    loss, _ = learner.update(buf)
    assert loss == pytest.approx(float(expected.detach()), rel=1e-6)


def test_a_training_episode_executes_actions_the_mask_forbids():
    cfg = cfg_(reward="global")
    env, buf, learner = make_run_env(cfg.task), EpisodeBuffer(3), maa2c.MAA2C(cfg)
    run_episode(env, learner.policy, policy_generator(0, 1), 7, n_cav=3, buffer=buf)
    t, n = buf.steps, buf.n_cav
    chosen_valid = np.take_along_axis(buf.mask[:t, :n], buf.actions[:t, :n, None], axis=2)
    assert not chosen_valid.all()  # e.g. LANE_RIGHT, never valid on this road
    assert np.all(buf.rewards[:t, :n] == buf.rewards[:t, :1])  # global reward: one value for all CAVs


# --- invalid actions in the env: ignored or clipped, as MDPVehicle does ----------------------------------
def _after_one_step(vehicles, action):
    env = make_env("hard", backend="fast")
    env.reset(scene=Scene(vehicles))
    mask = env.action_mask()[0]
    env.step([action])
    return mask, env, [a.copy() for a in env.arrays()]


@pytest.mark.parametrize(("vehicle", "action"), [
    (cav(AB0, 100, 25.0), rules.LANE_LEFT),      # no lane left of a-b-0
    (cav(AB0, 100, 25.0), rules.LANE_RIGHT),     # no lane right of it either
    (cav(BC1, 10, 25.0), rules.LANE_RIGHT),      # the merge lane's right side: nothing
    (cav(KB0, 10, 25.0), rules.LANE_LEFT),       # the ramp before the merge section: a single lane
    (cav(AB0, 100, 30.0, 30.0), rules.FASTER),   # top speed level: clipped, i.e. unchanged
    (cav(AB0, 100, 10.0, 10.0), rules.SLOWER),   # lowest speed level: clipped
])
def test_an_invalid_action_acts_as_idle(vehicle, action):
    mask, env, after = _after_one_step([vehicle], action)
    assert not mask[action]
    _, _, idle = _after_one_step([vehicle], rules.IDLE)
    for got, want in zip(after, idle, strict=True):
        assert np.array_equal(got, want)
    assert not env.arrays()[5].any()  # no crash


# --- config, ids -------------------------------------------------------------------------------------------
def test_config_defaults():  # bad input: tests/algos/test_algos_config.py
    cfg = MAA2CConfig()
    assert (cfg.algo, cfg.reward, cfg.tn, cfg.episodes, cfg.lr, cfg.rms_eps) == ("maa2c", "global", None, 20000,
                                                                                5e-4, 1e-5)


def test_benchmark_specs_resolve_to_exact_run_ids():
    from repro.experiments import registry

    for algo in registry.BENCHMARKS:
        spec = registry.benchmark(algo, "easy", 0)
        cfg = spec.train_config()
        assert cfg is not None and cfg.algo == algo and cfg.reward == "global" and cfg.tn is None
        assert spec.run_id == runs.run_id(cfg)
        assert type(cfg) is algorithms.get(algo).config_class()
