"""The trained actor of a benchmarl-mappo run as our policy (torch only: the default install tests such a run)."""

import numpy as np
import torch

from repro.algos.evaluate import policy_generator, run_episode
from repro.envs import make_env
from repro.interop.policy import BenchMARLPolicy, actor_network, load_policy, sample_categorical


def test_sampling_inverts_the_softmax_cdf_at_our_uniforms():
    rng = np.random.default_rng(0)
    logits, u = rng.normal(size=(200, 5)) * 3, rng.random(200)
    p = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    expected = [int(np.flatnonzero(np.cumsum(row) > ui)[0]) for row, ui in zip(p, u, strict=True)]
    assert sample_categorical(logits, u).tolist() == expected
    assert sample_categorical(np.zeros((2, 5)), np.array([0.0, 0.999999])).tolist() == [0, 4]


def test_a_saved_actor_plays_our_protocol_unmasked(tmp_path):
    """model.pt = actor_network's state_dict (BenchMARL's 25-256-256-5 Tanh MLP); the policy ignores the mask
    (the benchmarks run unmasked) and plays run_episode like any policy of ours, reproducibly."""
    g = torch.Generator().manual_seed(1)
    actor = actor_network(25, 256)
    with torch.no_grad():
        for p in actor.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * 0.3)
    torch.save(actor.state_dict(), tmp_path / "model.pt")
    policy = load_policy(tmp_path / "model.pt")
    obs = np.random.default_rng(2).normal(size=(4, 5, 5)).astype(np.float32)
    u = np.array([0.1, 0.4, 0.7, 0.95])
    masked = np.zeros((4, 5), bool)
    assert policy.act(obs, masked, u).tolist() == policy.act(obs, ~masked, u).tolist()
    with torch.no_grad():
        direct = actor(torch.from_numpy(obs.reshape(4, 25))).double().numpy()
    assert np.allclose(policy.logits(obs), direct)
    rows = [run_episode(make_env("easy", reward="global"), BenchMARLPolicy.from_state_dict(actor.state_dict()),
                        policy_generator(0, 3), 20) for _ in range(2)]
    assert rows[0] == rows[1] and 1 <= rows[0]["steps"] <= 100
