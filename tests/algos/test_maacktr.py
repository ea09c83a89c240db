"""MAACKTR, both variants: the shared network, the Fisher loss, one K-FAC step per agent (coded) or per episode
(standard) with seeded Fisher noise, and short runs (determinism, resume with the K-FAC state, test)."""

import math

import pytest
import torch
from algo_test_helpers import hand_buffer as shared_hand_buffer
from algo_test_helpers import same

from repro import runs
from repro.algos import evaluate, maa2c, maacktr
from repro.algos.config import MAACKTRConfig
from repro.algos.evaluate import EpisodeBuffer

EPISODES, EVAL_EVERY = 24, 8


def cfg_(**kw):
    """A coded config (the tests of the authors' implementation), unless ``variant`` says otherwise."""
    return MAACKTRConfig(**{"mode": "easy", "episodes": EPISODES, "eval_every": EVAL_EVERY, "variant": "coded", **kw})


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


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return maacktr.train(cfg_(), tmp_path_factory.mktemp("ref") / runs.run_id(cfg_()), progress=False)


def test_same_seed_same_run_without_the_global_rng(reference, tmp_path):
    torch_state = torch.random.get_rng_state()
    again = maacktr.train(cfg_(), tmp_path / "again", progress=False)
    assert torch.equal(torch.random.get_rng_state(), torch_state)
    for f in (runs.TRAIN_CSV, runs.EVALS_CSV, runs.MODEL):
        assert (again / f).read_bytes() == (reference / f).read_bytes(), f


def test_interrupted_and_resumed_run_is_bit_identical(reference, tmp_path):
    d = tmp_path / reference.name
    maacktr.train(cfg_(), d, progress=False, stop_after=12)  # K-FAC mid eigen cycle at the checkpoint
    maacktr.train(cfg_(), d, progress=False)
    ca, cb = (torch.load(x / runs.CHECKPOINT, weights_only=True) for x in (reference, d))
    ca.pop("wall_time_s"), cb.pop("wall_time_s")
    assert same(ca, cb) and ca["optimizer"]["steps"] > 10
    for f in (runs.TRAIN_CSV, runs.EVALS_CSV, runs.MODEL):
        assert (d / f).read_bytes() == (reference / f).read_bytes(), f


def test_test_run(reference):
    summary = evaluate.test_run(reference, progress=False)
    assert summary["episodes"] == 30 and summary["run_id"].startswith("maacktr-easy-global-wc200-s0-")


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
    for kwargs, words in [({"tn": 8}, "tn must be None"), ({"momentum": 1.0}, "momentum"),
                          ({"eigen_every": 0}, "eigen_every"), ({"kl_clip": 0}, "kl_clip"),
                          ({"reward": "x"}, "reward"), ({"variant": "x"}, "unknown variant"), ({"lr": 0}, "lr")]:
        with pytest.raises(ValueError, match=words):
            MAACKTRConfig(**kwargs)


# --- standard: one K-FAC step per episode on all agents' transitions --------------------------------------
def test_standard_takes_one_kfac_step_per_episode_on_the_whole_batch():
    from repro.algos import ma2c

    learner = maacktr.StandardMAACKTR(cfg_(variant="standard"))
    assert type(learner.net) is maa2c.ActorCritic and learner.optimizer.lr == 0.25
    buf = hand_buffer(n_cav=3)
    obs, _, actions, returns = ma2c.episode_batch(buf, learner.cfg)
    with torch.no_grad():
        logits, values = learner.net(obs)
    expected, _ = ma2c.a2c_loss(logits, values, actions, returns, 0.01, 1.0)
    loss, entropy = learner.update(buf)
    assert learner.optimizer.steps == 1 and obs.shape[0] == 3 * 5
    assert loss == pytest.approx(float(expected), rel=1e-6) and 0 < entropy <= math.log(5)
    # the K-FAC statistics are those of the 15 transitions: A of the first layer = mean of x x'
    x = obs.reshape(15, 25)
    torch.testing.assert_close(learner.optimizer.m_aa[0], x.T @ x / 15)


def test_standard_run_deterministic_resumes_and_tests(tmp_path):
    cfg = cfg_(variant="standard")
    a = maacktr.train(cfg, tmp_path / "a" / runs.run_id(cfg), progress=False)
    assert a.name.startswith("maacktr-easy-global-wc200-standard-s0-")
    b = tmp_path / "b" / a.name
    maacktr.train(cfg, b, progress=False, stop_after=12)
    maacktr.train(cfg, b, progress=False)
    for f in (runs.TRAIN_CSV, runs.EVALS_CSV, runs.MODEL):
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    assert runs.read_manifest(a)["config"]["variant"] == "standard"
    assert torch.load(a / runs.CHECKPOINT, weights_only=True)["optimizer"]["steps"] == EPISODES
    assert evaluate.test_run(a, progress=False)["episodes"] == 30
