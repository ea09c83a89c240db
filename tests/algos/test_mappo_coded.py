"""MAPPO's coded variant (repro.algos.mappo_coded): the networks (actor, Q(s,a) critic), the clipped loss, the
per-agent update, the target refresh every 3 episodes.  Its runs are tests/algos/test_trainer.py's."""

import math

import numpy as np
import pytest
import torch
from algo_test_helpers import hand_buffer, same

from repro.algos import losses, mappo_coded
from repro.algos.config import MAPPOConfig
from repro.algos.evaluate import policy_generator
from repro.algos.maa2c import NumpyPolicy
from repro.algos.returns import agent_batches


def cfg_(**kw):
    return MAPPOConfig(**{"mode": "easy", "variant": "coded", **kw})


# --- networks ---------------------------------------------------------------------------------------------
def test_actor_and_q_critic_shapes():
    net = mappo_coded.MAPPONet(policy_generator(0, 0))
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
    q = mappo_coded.MAPPONet(policy_generator(0, 0)).q
    obs = torch.randn(5, 5, 5, generator=torch.Generator().manual_seed(0))
    actions = torch.arange(5)
    h = torch.relu(q.fc1(obs.reshape(5, 25)))
    expected = q.value(torch.relu(q.fc2(torch.cat([h, torch.eye(5)], dim=1)))).squeeze(-1)
    assert torch.allclose(q(obs, actions), expected)
    same_state = obs[:1].expand(5, 5, 5)
    assert len(set(q(same_state, actions).tolist())) == 5  # Q depends on the action


def test_numpy_policy_acts_with_the_actor_unmasked():
    net = mappo_coded.MAPPONet(policy_generator(0, 0))
    policy = NumpyPolicy(net.policy)
    obs = np.random.default_rng(1).normal(size=(8, 5, 5)).astype(np.float32)
    np.testing.assert_allclose(policy.logits(obs), net.policy(torch.from_numpy(obs)).detach().numpy(),
                               rtol=1e-5, atol=1e-5)
    no_lane_change = np.ones((8, 5), bool)
    no_lane_change[:, [0, 2]] = False
    assert {0, 2} & set(policy.act(obs, no_lane_change, np.linspace(0, 1, 8, endpoint=False)).tolist())


# --- loss -------------------------------------------------------------------------------------------------
# --- loss -------------------------------------------------------------------------------------------------
def test_ppo_clip_loss_value():
    ratio = torch.tensor([1.5, 0.5, 1.1, 0.7])
    advantage = torch.tensor([2.0, -1.0, 1.0, 3.0])
    old = torch.zeros(4)
    # min(r A, clip(r, 0.8, 1.2) A): 1.5*2 -> 2.4; 0.5*-1 -> -0.8; 1.1*1 -> 1.1; 0.7*3 -> 2.1 (unclipped smaller)
    loss = losses.ppo_clip_loss(torch.log(ratio), old, advantage, 0.2)
    assert math.isclose(float(loss), -(2.4 - 0.8 + 1.1 + 2.1) / 4, rel_tol=1e-6)


def test_clipped_samples_get_no_gradient():
    logp = torch.log(torch.tensor([1.5, 1.0])).requires_grad_()
    losses.ppo_clip_loss(logp, torch.zeros(2), torch.tensor([2.0, 2.0]), 0.2).backward()
    assert logp.grad[0] == 0 and logp.grad[1] == pytest.approx(-1.0)  # d(-r A / 2)/d logp = -r A / 2


# --- update -----------------------------------------------------------------------------------------------
def test_first_agent_step_is_the_hand_computed_loss():
    """One agent, first update: old policy = live policy (ratio 1), so actor loss = -mean(G - Q_target);
    the actor step leaves the critic alone, so critic loss = MSE(Q(s, a), G) with the initial critic."""
    cfg = cfg_()
    learner = mappo_coded.MAPPO(cfg)
    buf = hand_buffer(n_cav=1)
    (obs, actions, returns), = agent_batches(buf, cfg)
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
    learner = mappo_coded.MAPPO(cfg_())
    learner.update(hand_buffer(n_cav=3))
    for opt in (learner.actor_optimizer, learner.critic_optimizer):
        assert {int(s["step"]) for s in opt.state_dict()["state"].values()} == {3}


def test_old_policy_and_target_critic_refresh_every_3_episodes():
    learner = mappo_coded.MAPPO(cfg_())
    snapshot = {k: v.clone() for k, v in learner.net.state_dict().items()}
    for k in range(1, 7):
        learner.update(hand_buffer(seed=k))
        target, live = learner.target.state_dict(), learner.net.state_dict()
        if k % 3 == 0:
            assert same(target, live)
            snapshot = {n: v.clone() for n, v in live.items()}
        else:
            assert same(target, snapshot) and not same(target, live)
