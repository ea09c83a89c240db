"""MAACKTR, both variants: the shared network, the Fisher loss, one K-FAC step per agent (coded) or per episode
(standard) with seeded Fisher noise, the config.  Its runs (determinism, resume with the K-FAC state, test,
curriculum, CLI) are tests/algos/test_trainer.py's."""

import math

import pytest
import torch
from algo_test_helpers import hand_buffer as shared_hand_buffer
from algo_test_helpers import same

from repro.algos import losses, maa2c, maacktr
from repro.algos.config import MAACKTRConfig
from repro.algos.evaluate import EpisodeBuffer
from repro.algos.returns import episode_batch


def cfg_(**kw):
    """A coded config (the tests of the authors' implementation), unless ``variant`` says otherwise."""
    return MAACKTRConfig(**{"mode": "easy", "variant": "coded", **kw})


def hand_buffer(n_cav=2, steps=5, seed=0) -> EpisodeBuffer:
    return shared_hand_buffer(n_cav, steps, seed)


def test_network_is_maa2cs_shared_trunk():
    learner = maacktr.MAACKTR(cfg_())
    assert type(learner.net) is maa2c.ActorCritic
    assert sum(p.numel() for p in learner.net.parameters()) == 20614
    assert [tuple(layer.weight.shape) for layer in learner.optimizer.layers] == [(128, 25), (128, 128), (5, 128),
                                                                                 (1, 128)]


def test_fisher_loss_value():
    logits = torch.log(torch.tensor([[0.5, 0.25, 0.25, 1e-9, 1e-9], [0.1, 0.1, 0.6, 0.1, 0.1]]))
    values, noise = torch.tensor([1.0, 2.0]), torch.tensor([0.5, -1.0])
    got = maacktr.fisher_loss(logits, values, torch.tensor([0, 2]), noise, 1.0)
    expected = (math.log(0.5) + math.log(0.6)) / 2 - (0.25 + 1.0) / 2
    assert float(got) == pytest.approx(expected, rel=1e-5)


def test_one_kfac_step_per_agent_with_seeded_fisher_noise():
    a, b = maacktr.MAACKTR(cfg_()), maacktr.MAACKTR(cfg_())
    noise_state = a.noise.get_state()
    a.update(hand_buffer(n_cav=3))
    assert a.optimizer.steps == 3 and all(m is not None for m in a.optimizer.m_gg)
    assert not torch.equal(a.noise.get_state(), noise_state)  # 3 Fisher passes drew from the run's stream
    b.update(hand_buffer(n_cav=3))
    assert same(a.state_dict(), b.state_dict())
    c = maacktr.MAACKTR(cfg_(seed=1))
    c.net.load_state_dict(a.net.state_dict())  # same weights, other Fisher noise stream
    assert not torch.equal(c.noise.get_state(), noise_state)


def test_update_returns_the_a2c_loss_and_moves_the_weights():
    learner = maacktr.MAACKTR(cfg_())
    before = {k: v.clone() for k, v in learner.net.state_dict().items()}
    loss, entropy = learner.update(hand_buffer(n_cav=1))
    assert math.isfinite(loss) and 0 < entropy <= math.log(5)
    assert not same(before, learner.net.state_dict())


def test_config_defaults_and_errors():
    cfg = MAACKTRConfig(variant="coded")
    assert (cfg.reward, cfg.tn, cfg.lr, cfg.momentum, cfg.stat_decay, cfg.kl_clip, cfg.damping) == (
        "global", None, 5e-4, 0.9, 0.99, 0.001, 0.01)
    assert (cfg.weight_decay, cfg.stats_every, cfg.eigen_every, cfg.entropy_coef, cfg.value_coef) == (0, 1, 10, 0.01, 1)
    std = MAACKTRConfig()  # K-FAC's published constants (ikostrikov's / Wu et al.'s)
    assert (std.variant, std.lr, std.momentum, std.kl_clip, std.damping, std.stat_decay) == (
        "standard", 0.25, 0.9, 0.001, 0.01, 0.99)
    assert (std.stats_every, std.eigen_every) == (1, 10)
    assert MAACKTRConfig(lr=0.1).lr == 0.1 and MAACKTRConfig(variant="coded", lr=0.1).lr == 0.1
    for kwargs, words in [({"momentum": 1.0}, "momentum"), ({"eigen_every": 0}, "eigen_every"),
                          ({"kl_clip": 0}, "kl_clip"), ({"variant": "x"}, "unknown variant"),
                          ({"stats_every": 1.5}, "stats_every must be an integer")]:
        with pytest.raises(ValueError, match=words):
            MAACKTRConfig(**kwargs)


# --- standard: one K-FAC step per episode on all agents' transitions --------------------------------------
def test_standard_takes_one_kfac_step_per_episode_on_the_whole_batch():
    learner = maacktr.StandardMAACKTR(cfg_(variant="standard"))
    assert type(learner.net) is maa2c.ActorCritic and learner.optimizer.lr == 0.25
    buf = hand_buffer(n_cav=3)
    obs, _, actions, returns = episode_batch(buf, learner.cfg)
    with torch.no_grad():
        logits, values = learner.net(obs)
    expected, _ = losses.a2c_loss(logits, values, actions, returns, 0.01, 1.0)
    loss, entropy = learner.update(buf)
    assert learner.optimizer.steps == 1 and obs.shape[0] == 3 * 5
    assert loss == pytest.approx(float(expected), rel=1e-6) and 0 < entropy <= math.log(5)
    # the K-FAC statistics are those of the 15 transitions: A of the first layer = mean of x x'
    x = obs.reshape(15, 25)
    torch.testing.assert_close(learner.optimizer.m_aa[0], x.T @ x / 15)
