"""MAPPO, standard variant (repro.algos.mappo): the centralised V on the global state, the clipped value loss,
the batch of episodes and its epochs; the config of both variants and the CLI's --variant.  Its runs
(determinism, resume mid-batch, test, curriculum) are tests/algos/test_trainer.py's."""

import math

import numpy as np
import pytest
import torch
from algo_test_helpers import hand_buffer, same

from repro import runs
from repro.algos import mappo
from repro.algos.config import MAPPOConfig
from repro.algos.evaluate import policy_generator
from repro.algos.maa2c import NumpyPolicy
from repro.algos.mappo_coded import MAPPONet
from repro.algos.nets import log_prob
from repro.algos.returns import gae


def std_cfg(**kw):
    return MAPPOConfig(**{"mode": "easy", **kw})


# --- config -----------------------------------------------------------------------------------------------
def test_config_defaults_and_errors():
    cfg = MAPPOConfig(variant="coded")
    assert (cfg.reward, cfg.tn, cfg.lr, cfg.critic_lr, cfg.rms_eps, cfg.clip_eps, cfg.target_update_every) == (
        "global", None, 5e-4, 5e-4, 1e-8, 0.2, 3)
    assert (cfg.rms_alpha, cfg.grad_clip, cfg.gae_lambda, cfg.epochs, cfg.entropy_coef) == (0.99, 5.0, None, None, None)
    std = MAPPOConfig()
    assert std.variant == "standard"
    assert (std.lr, std.critic_lr, std.adam_eps, std.grad_clip, std.gamma, std.gae_lambda, std.clip_eps) == (
        5e-4, 5e-4, 1e-5, 10.0, 0.99, 0.95, 0.2)
    assert (std.epochs, std.batch_episodes, std.value_clip, std.entropy_coef, std.value_coef, std.huber_delta) == (
        15, 10, 0.2, 0.01, 1.0, 10.0)
    assert (std.rms_alpha, std.rms_eps, std.target_update_every) == (None, None, None)
    for kwargs, words in [({"clip_eps": 1.5}, "clip_eps"),
                          ({"variant": "coded", "target_update_every": 0}, "target_update_every"),
                          ({"critic_lr": -1}, "critic_lr"), ({"variant": "new"}, "unknown variant"),
                          ({"rms_alpha": 0.9}, "rms_alpha does not apply to the standard variant"),
                          ({"variant": "coded", "epochs": 3}, "epochs does not apply to the coded variant"),
                          ({"gae_lambda": 1.5}, "gae_lambda"), ({"batch_episodes": 0}, "batch_episodes"),
                          ({"epochs": 2.5}, "epochs must be an integer")]:
        with pytest.raises(ValueError, match=words):
            MAPPOConfig(**kwargs)


# --- the global state -------------------------------------------------------------------------------------
def test_scene_state_is_every_vehicle_padded_on_both_backends():
    from repro.sim import make_env

    for mode, rows in (("easy", 6), ("hard", 11)):
        states = []
        for backend in ("fast", "highway"):
            env = make_env(mode, backend=backend, reward="global")
            env.reset(seed=3)
            for _ in range(4):
                env.step(np.full(env.n_cav, 3))  # FASTER
            s = env.scene_state()
            x, y, h, v, _, _, is_cav, _ = env.arrays()
            n = env.n
            assert s.shape == (rows, 6) and s.dtype == np.float32 and env.max_vehicles == rows
            np.testing.assert_array_equal(s[:n, 0], 1.0)
            np.testing.assert_array_equal(s[n:], 0.0)
            np.testing.assert_array_equal(s[:n, 1], is_cav[:n].astype(np.float32))
            assert s[:env.n_cav, 1].all() and not s[env.n_cav:n, 1].any()  # CAVs first
            np.testing.assert_allclose(s[:n, 2:4], np.stack([x[:n] / 150, y[:n] / 12], 1), rtol=1e-6)
            np.testing.assert_allclose(s[:n, 4], v[:n] * np.cos(h[:n]) / 45, rtol=1e-5, atol=1e-7)
            states.append(s)
            env.close()
        np.testing.assert_array_equal(states[0], states[1])  # the backends are bit-identical


def scene_buffer(n_cav=2, steps=4, seed=0, rows=6):
    buf = hand_buffer(n_cav, steps, seed)
    buf.scenes = np.random.default_rng(seed + 100).normal(size=(buf.obs.shape[0], rows, 6)).astype(np.float32)
    return buf


def test_critic_state_is_ego_observation_scene_and_time():
    buf = scene_buffer(n_cav=2, steps=4)
    s = mappo.critic_states(buf)
    assert s.shape == (4, 2, mappo.state_dim(6)) == (4, 2, 25 + 36 + 1)
    for t in range(4):
        for j in range(2):
            np.testing.assert_array_equal(s[t, j, :25], buf.obs[t, j].reshape(25))
            np.testing.assert_array_equal(s[t, j, 25:61], buf.scenes[t].reshape(36))
            assert s[t, j, 61] == np.float32(t / 100)


def test_standard_network_shapes():
    net = mappo.StandardMAPPONet(policy_generator(0, 0), scene_rows=11)
    shapes = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    assert shapes == {
        "policy.fc1.weight": (128, 25), "policy.fc1.bias": (128,), "policy.fc2.weight": (128, 128),
        "policy.fc2.bias": (128,), "policy.actor.weight": (5, 128), "policy.actor.bias": (5,),
        "v.fc1.weight": (128, 92), "v.fc1.bias": (128,), "v.fc2.weight": (128, 128), "v.fc2.bias": (128,),
        "v.value.weight": (1, 128), "v.value.bias": (1,)}


def test_load_policy_reads_the_actor_of_either_variant(tmp_path):
    obs = np.random.default_rng(1).normal(size=(4, 5, 5)).astype(np.float32)
    for net in (MAPPONet(policy_generator(0, 0)), mappo.StandardMAPPONet(policy_generator(1, 0))):
        torch.save(net.state_dict(), tmp_path / "model.pt")
        np.testing.assert_array_equal(mappo.load_policy(tmp_path / "model.pt").logits(obs),
                                      NumpyPolicy(net.policy).logits(obs))


# --- value loss -------------------------------------------------------------------------------------------
def test_clipped_value_loss_takes_the_larger_huber():
    old = torch.tensor([0.0, 0.0, 0.0])
    new = torch.tensor([1.0, 0.1, -20.0])
    target = torch.tensor([1.0, 0.1, 0.0])
    # clipped to old +- 0.2: [0.2, 0.1, -0.2]; huber (delta 10) of the errors
    unclipped = [0.0, 0.0, 10 * (20 - 5)]
    clipped = [0.5 * 0.8 ** 2, 0.0, 0.5 * 0.2 ** 2]
    expected = np.mean(np.maximum(unclipped, clipped))
    assert float(mappo.clipped_value_loss(new, old, target, 0.2, 10.0)) == pytest.approx(expected, rel=1e-6)


# --- the update ---------------------------------------------------------------------------------
def test_standard_update_waits_for_a_batch_then_takes_epoch_steps():
    learner = mappo.StandardMAPPO(std_cfg(batch_episodes=3, epochs=4))
    before = {k: v.clone() for k, v in learner.net.state_dict().items()}
    for k in range(2):
        loss, entropy = learner.update(scene_buffer(seed=k))
        assert math.isnan(loss) and 0 < entropy <= math.log(5)
        assert same(before, learner.net.state_dict()) and len(learner.pending) == k + 1
    loss, _ = learner.update(scene_buffer(seed=2))
    assert math.isfinite(loss) and learner.pending == [] and learner.updates == 1
    for opt in (learner.actor_optimizer, learner.critic_optimizer):
        assert {int(s["step"]) for s in opt.state_dict()["state"].values()} == {4}
    assert learner.value_norm.debias > 0 and not same(before, learner.net.state_dict())
    obs = np.random.default_rng(0).normal(size=(3, 5, 5)).astype(np.float32)  # the acting policy is re-synced
    np.testing.assert_allclose(learner.policy.logits(obs), learner.net.policy(torch.from_numpy(obs)).detach(),
                               rtol=1e-5, atol=1e-5)


def test_standard_batch_advantages_and_returns():
    learner = mappo.StandardMAPPO(std_cfg(batch_episodes=3))
    for k in range(2):  # two episodes of a batch of three: collected, not learnt from yet
        learner.update(scene_buffer(n_cav=k + 1, seed=k))
    eps = learner.pending
    obs, states, actions, adv, ret, old_logp, old_v = learner._batch(eps)
    assert obs.shape == (4 * 1 + 4 * 2, 25) and states.shape == (12, 62) and actions.shape == (12,)
    assert float(adv.mean()) == pytest.approx(0, abs=1e-6) and float(adv.std(unbiased=False)) == pytest.approx(1, 1e-4)
    # returns = GAE + V with V denormalised by the stats before this batch (mean 0, std 0.1), then normalised
    # by the stats after it
    with torch.no_grad():
        v0 = learner.net.v(eps[0]["states"].reshape(4, -1)).double().numpy().reshape(4, 1) * 0.1
    r0 = gae(eps[0]["rewards"].numpy(), v0, 0.99, 0.95) + v0
    np.testing.assert_allclose(ret[:4].numpy(), learner.value_norm.normalize(r0[:, 0]), rtol=1e-5, atol=1e-6)
    with torch.no_grad():
        np.testing.assert_allclose(old_logp, log_prob(learner.net.policy(obs), actions), rtol=1e-6)


# --- CLI --------------------------------------------------------------------------------------------------
def test_cli_variant_option(tmp_path, capsys):
    from repro.cli import main

    base = ["train", "--algo", "mappo", "--mode", "easy", "--episodes", "2", "--eval-every", "2"]
    assert main(base + ["--variant", "coded", "--run-dir", str(tmp_path / "c")]) == 0
    coded = MAPPOConfig(mode="easy", episodes=2, eval_every=2, variant="coded")
    assert runs.read_manifest(tmp_path / "c")["run_id"] == runs.run_id(coded) == \
        f"mappo-easy-global-wc200-s0-{runs.config_hash(coded)}"
    assert main(base + ["--batch-episodes", "1", "--epochs", "1", "--run-dir", str(tmp_path / "s")]) == 0
    m = runs.read_manifest(tmp_path / "s")
    assert m["config"]["variant"] == "standard" and m["name"] == "mappo-easy-global-wc200-standard-s0"
    capsys.readouterr()
    assert main(base + ["--variant", "coded", "--epochs", "3"]) == 2
    assert "epochs does not apply to the coded variant of mappo" in capsys.readouterr().err
    assert main(["train", "--algo", "ma2c", "--variant", "coded", "--episodes", "1"]) == 2
    assert "--variant does not apply to --algo ma2c" in capsys.readouterr().err
