"""MAPPO, both variants.  Coded: the networks (actor, Q(s,a) critic), the clipped loss, the per-agent update,
the target refresh every 3 episodes.  Standard: the centralised V on the global state, GAE, ValueNorm, the
clipped value loss, the batch of episodes and its epochs.  Short runs of both (determinism, resume, test)."""

import math

import numpy as np
import pytest
import torch
from algo_test_helpers import hand_buffer, same

from repro import runs
from repro.algos import evaluate, mappo
from repro.algos.config import MAPPOConfig
from repro.algos.evaluate import policy_generator

EPISODES, EVAL_EVERY = 16, 8


def cfg_(**kw):
    """A coded config (the tests of the authors' implementation), unless ``variant`` says otherwise."""
    return MAPPOConfig(**{"mode": "easy", "episodes": EPISODES, "eval_every": EVAL_EVERY, "variant": "coded", **kw})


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
    for kwargs, words in [({"tn": 3}, "tn must be None"), ({"clip_eps": 1.5}, "clip_eps"),
                          ({"variant": "coded", "target_update_every": 0}, "target_update_every"),
                          ({"critic_lr": -1}, "critic_lr"), ({"variant": "new"}, "unknown variant"),
                          ({"rms_alpha": 0.9}, "rms_alpha does not apply to the standard variant"),
                          ({"variant": "coded", "epochs": 3}, "epochs does not apply to the coded variant"),
                          ({"gae_lambda": 1.5}, "gae_lambda"), ({"batch_episodes": 0}, "batch_episodes"),
                          ({"epochs": 2.5}, "epochs must be an integer")]:
        with pytest.raises(ValueError, match=words):
            MAPPOConfig(**kwargs)


# --- standard: the global state ---------------------------------------------------------------------------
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
    for net in (mappo.MAPPONet(policy_generator(0, 0)), mappo.StandardMAPPONet(policy_generator(1, 0))):
        torch.save(net.state_dict(), tmp_path / "model.pt")
        np.testing.assert_array_equal(mappo.load_policy(tmp_path / "model.pt").logits(obs),
                                      mappo.NumpyPolicy(net.policy).logits(obs))


# --- standard: GAE, ValueNorm, value loss -----------------------------------------------------------------
def test_gae_by_hand():
    r = np.array([[1.0], [2.0], [3.0]])
    v = np.array([[0.5], [1.0], [2.0]])
    g, lam = 0.9, 0.5
    d2 = 3.0 - 2.0  # terminal after the last step: V = 0
    d1 = 2.0 + g * 2.0 - 1.0
    d0 = 1.0 + g * 1.0 - 0.5
    a2, a1 = d2, d1 + g * lam * d2
    a0 = d0 + g * lam * a1
    np.testing.assert_allclose(mappo.gae(r, v, g, lam)[:, 0], [a0, a1, a2])
    # lambda = 1: the Monte-Carlo return minus V; lambda = 0: the one-step TD errors
    np.testing.assert_allclose(mappo.gae(r, v, g, 1.0), discounted(r, g) - v)
    np.testing.assert_allclose(mappo.gae(r, v, g, 0.0)[:, 0], [d0, d1, d2])


def discounted(r, g):
    from repro.algos.ma2c import discounted_returns

    return discounted_returns(r, g)


def test_value_norm_debiased_running_moments():
    vn = mappo.ValueNorm()
    assert vn.stats() == (0.0, 0.1)  # nothing seen: mean 0, variance floor 1e-2
    vn.update(np.array([1.0, 3.0]))
    mean, std = vn.stats()
    assert mean == pytest.approx(2.0) and std == pytest.approx(1.0)  # debiased: the first batch's moments
    vn.update(np.array([5.0, 7.0]))
    b = mappo.VALUE_NORM_BETA
    m = (b * (1 - b) * 2 + (1 - b) * 6) / (b * (1 - b) + (1 - b))
    assert vn.stats()[0] == pytest.approx(m, rel=1e-9)
    x = np.array([0.3, -2.0])
    np.testing.assert_allclose(vn.denormalize(vn.normalize(x)), x)
    other = mappo.ValueNorm()
    other.load_state_dict(vn.state_dict())
    assert other.stats() == vn.stats()


def test_clipped_value_loss_takes_the_larger_huber():
    old = torch.tensor([0.0, 0.0, 0.0])
    new = torch.tensor([1.0, 0.1, -20.0])
    target = torch.tensor([1.0, 0.1, 0.0])
    # clipped to old +- 0.2: [0.2, 0.1, -0.2]; huber (delta 10) of the errors
    unclipped = [0.0, 0.0, 10 * (20 - 5)]
    clipped = [0.5 * 0.8 ** 2, 0.0, 0.5 * 0.2 ** 2]
    expected = np.mean(np.maximum(unclipped, clipped))
    assert float(mappo.clipped_value_loss(new, old, target, 0.2, 10.0)) == pytest.approx(expected, rel=1e-6)


# --- standard: the update ---------------------------------------------------------------------------------
def std_cfg(**kw):
    return cfg_(variant="standard", **kw)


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
    r0 = mappo.gae(eps[0]["rewards"].numpy(), v0, 0.99, 0.95) + v0
    np.testing.assert_allclose(ret[:4].numpy(), learner.value_norm.normalize(r0[:, 0]), rtol=1e-5, atol=1e-6)
    with torch.no_grad():
        np.testing.assert_allclose(old_logp, mappo._log_prob(learner.net.policy(obs), actions), rtol=1e-6)


# --- standard: short runs ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def standard_reference(tmp_path_factory):
    cfg = std_cfg(batch_episodes=3, epochs=2)
    return mappo.train(cfg, tmp_path_factory.mktemp("std") / runs.run_id(cfg), progress=False)


def test_standard_run_is_deterministic_and_resumes_mid_batch(standard_reference, tmp_path):
    cfg = std_cfg(batch_episodes=3, epochs=2)
    assert standard_reference.name.startswith("mappo-easy-global-wc200-standard-s0-")
    d = tmp_path / standard_reference.name
    mappo.train(cfg, d, progress=False, stop_after=12)  # checkpoint at 8: 2 episodes of the 3rd batch pending
    assert len(torch.load(d / runs.CHECKPOINT, weights_only=True)["pending"]) == 2
    mappo.train(cfg, d, progress=False)
    ca, cb = (torch.load(x / runs.CHECKPOINT, weights_only=True) for x in (standard_reference, d))
    ca.pop("wall_time_s"), cb.pop("wall_time_s")
    losses = [np.array(c["train_rows"].pop("loss")) for c in (ca, cb)]  # NaN where no batch completed
    np.testing.assert_array_equal(*losses)
    assert np.isnan(losses[0]).sum() == 16 - 5 and same(ca, cb)
    for f in (runs.TRAIN_CSV, runs.EVALS_CSV, runs.MODEL):
        assert (d / f).read_bytes() == (standard_reference / f).read_bytes(), f
    assert runs.read_manifest(d)["config"]["variant"] == "standard"


def test_standard_test_run_and_index_variant(standard_reference, tmp_path):
    import shutil

    from repro.experiments.cache import index_rows

    summary = evaluate.test_run(standard_reference, progress=False)
    assert summary["episodes"] == 30
    shutil.copytree(standard_reference, tmp_path / "runs" / standard_reference.name)
    (row,) = index_rows(tmp_path)
    assert (row["algo"], row["variant"], row["status"]) == ("mappo", "standard", "complete")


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


def test_curriculum_parent_must_be_of_the_same_variant(standard_reference):
    child = std_cfg(init_from=str(standard_reference))
    assert mappo.StandardMAPPO(child).net.state_dict().keys() == torch.load(
        standard_reference / runs.MODEL, weights_only=True).keys()
    with pytest.raises(ValueError, match="a standard MAPPO run, this run is coded"):
        mappo.MAPPO(cfg_(init_from=str(standard_reference)))
