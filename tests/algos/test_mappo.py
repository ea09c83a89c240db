"""MAPPO: the networks (actor, Q(s,a) critic), the clipped loss, the per-agent update, the target refresh
every 3 episodes, and short runs (determinism, resume, test)."""

import math

import numpy as np
import pytest
import torch
from algo_test_helpers import hand_buffer, same

from repro.algos import evaluate, mappo, runs
from repro.algos.config import MAPPOConfig
from repro.algos.evaluate import policy_generator

EPISODES, EVAL_EVERY = 16, 8


def cfg_(**kw):
    return MAPPOConfig(**{"mode": "easy", "episodes": EPISODES, "eval_every": EVAL_EVERY, **kw})


# --- networks ---------------------------------------------------------------------------------------------
def test_actor_and_q_critic_shapes():
    net = mappo.MAPPONet(policy_generator(0, 0))
    shapes = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    assert shapes == {
        "policy.fc1.weight": (128, 25), "policy.fc1.bias": (128,), "policy.fc2.weight": (128, 128),
        "policy.fc2.bias": (128,), "policy.actor.weight": (5, 128), "policy.actor.bias": (5,),
        "q.fc1.weight": (128, 25), "q.fc1.bias": (128,), "q.fc2.weight": (128, 133), "q.fc2.bias": (128,),
        "q.value.weight": (1, 128), "q.value.bias": (1,),
    }
    assert sum(p.numel() for p in net.policy.parameters()) == 3328 + 16512 + 645
    assert sum(p.numel() for p in net.q.parameters()) == 3328 + 133 * 128 + 128 + 129


def test_q_critic_concatenates_the_one_hot_action():
    q = mappo.MAPPONet(policy_generator(0, 0)).q
    obs = torch.randn(5, 5, 5, generator=torch.Generator().manual_seed(0))
    actions = torch.arange(5)
    h = torch.relu(q.fc1(obs.reshape(5, 25)))
    expected = q.value(torch.relu(q.fc2(torch.cat([h, torch.eye(5)], dim=1)))).squeeze(-1)
    assert torch.allclose(q(obs, actions), expected)
    same_state = obs[:1].expand(5, 5, 5)
    assert len(set(q(same_state, actions).tolist())) == 5  # Q depends on the action


def test_numpy_policy_acts_with_the_actor_unmasked():
    net = mappo.MAPPONet(policy_generator(0, 0))
    policy = mappo.NumpyPolicy(net.policy)
    obs = np.random.default_rng(1).normal(size=(8, 5, 5)).astype(np.float32)
    np.testing.assert_allclose(policy.logits(obs), net.policy(torch.from_numpy(obs)).detach().numpy(),
                               rtol=1e-5, atol=1e-5)
    no_lane_change = np.ones((8, 5), bool)
    no_lane_change[:, [0, 2]] = False
    assert {0, 2} & set(policy.act(obs, no_lane_change, np.linspace(0, 1, 8, endpoint=False)).tolist())


# --- loss -------------------------------------------------------------------------------------------------
def test_ppo_clip_loss_value():
    ratio = torch.tensor([1.5, 0.5, 1.1, 0.7])
    advantage = torch.tensor([2.0, -1.0, 1.0, 3.0])
    old = torch.zeros(4)
    # min(r A, clip(r, 0.8, 1.2) A): 1.5*2 -> 2.4; 0.5*-1 -> -0.8; 1.1*1 -> 1.1; 0.7*3 -> 2.1 (unclipped smaller)
    loss = mappo.ppo_clip_loss(torch.log(ratio), old, advantage, 0.2)
    assert math.isclose(float(loss), -(2.4 - 0.8 + 1.1 + 2.1) / 4, rel_tol=1e-6)


def test_clipped_samples_get_no_gradient():
    logp = torch.log(torch.tensor([1.5, 1.0])).requires_grad_()
    mappo.ppo_clip_loss(logp, torch.zeros(2), torch.tensor([2.0, 2.0]), 0.2).backward()
    assert logp.grad[0] == 0 and logp.grad[1] == pytest.approx(-1.0)  # d(-r A / 2)/d logp = -r A / 2


# --- update -----------------------------------------------------------------------------------------------
def test_first_agent_step_is_the_hand_computed_loss():
    """One agent, first update: old policy = live policy (ratio 1), so actor loss = -mean(G - Q_target);
    the actor step leaves the critic alone, so critic loss = MSE(Q(s, a), G) with the initial critic."""
    cfg = cfg_()
    learner = mappo.MAPPO(cfg)
    buf = hand_buffer(n_cav=1)
    (obs, actions, returns), = mappo.agent_batches(buf, cfg)
    g, acc = np.zeros(4), 0.0
    for t in range(3, -1, -1):  # Monte-Carlo return of reward / 20, bootstrap 0
        acc = buf.rewards[t, 0] / 20 + 0.99 * acc
        g[t] = acc
    np.testing.assert_allclose(returns.numpy(), g, rtol=1e-6)
    with torch.no_grad():
        q = learner.net.q(obs, actions)
    expected = float(-(returns - q).mean() + (q - returns).pow(2).mean())
    loss, entropy = learner.update(buf)
    assert loss == pytest.approx(expected, rel=1e-5)
    assert 0 < entropy <= math.log(5)


def test_one_actor_and_one_critic_step_per_agent():
    learner = mappo.MAPPO(cfg_())
    learner.update(hand_buffer(n_cav=3))
    for opt in (learner.actor_optimizer, learner.critic_optimizer):
        assert {int(s["step"]) for s in opt.state_dict()["state"].values()} == {3}


def test_old_policy_and_target_critic_refresh_every_3_episodes():
    learner = mappo.MAPPO(cfg_())
    snapshot = {k: v.clone() for k, v in learner.net.state_dict().items()}
    for k in range(1, 7):
        learner.update(hand_buffer(seed=k))
        target, live = learner.target.state_dict(), learner.net.state_dict()
        if k % 3 == 0:
            assert same(target, live)
            snapshot = {n: v.clone() for n, v in live.items()}
        else:
            assert same(target, snapshot) and not same(target, live)


# --- short runs -------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return mappo.train(cfg_(), tmp_path_factory.mktemp("ref") / runs.run_id(cfg_()), progress=False)


def test_same_seed_same_run_without_the_global_rng(reference, tmp_path):
    torch_state = torch.random.get_rng_state()
    again = mappo.train(cfg_(), tmp_path / "again", progress=False)
    assert torch.equal(torch.random.get_rng_state(), torch_state)
    for f in (runs.TRAIN_CSV, runs.EVALS_CSV, runs.MODEL):
        assert (again / f).read_bytes() == (reference / f).read_bytes(), f


def test_interrupted_and_resumed_run_is_bit_identical(reference, tmp_path):
    d = tmp_path / reference.name
    mappo.train(cfg_(), d, progress=False, stop_after=12)  # checkpoint at 8 (updates 8: mid refresh cycle)
    assert torch.load(d / runs.CHECKPOINT, weights_only=True)["updates"] == 8
    mappo.train(cfg_(), d, progress=False)
    ca, cb = (torch.load(x / runs.CHECKPOINT, weights_only=True) for x in (reference, d))
    ca.pop("wall_time_s"), cb.pop("wall_time_s")
    assert same(ca, cb)
    for f in (runs.TRAIN_CSV, runs.EVALS_CSV, runs.MODEL):
        assert (d / f).read_bytes() == (reference / f).read_bytes(), f


def test_test_run(reference):
    summary = evaluate.test_run(reference, progress=False)
    assert summary["episodes"] == 30 and summary["run_id"].startswith("mappo-easy-global-wc200-s0-")


def test_config_defaults_and_errors():
    cfg = MAPPOConfig()
    assert (cfg.reward, cfg.tn, cfg.lr, cfg.critic_lr, cfg.rms_eps, cfg.clip_eps, cfg.target_update_every) == (
        "global", None, 5e-4, 5e-4, 1e-8, 0.2, 3)
    for kwargs, words in [({"tn": 3}, "tn must be None"), ({"clip_eps": 1.5}, "clip_eps"),
                          ({"target_update_every": 0}, "target_update_every"), ({"critic_lr": -1}, "critic_lr")]:
        with pytest.raises(ValueError, match=words):
            MAPPOConfig(**kwargs)
