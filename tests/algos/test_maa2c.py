"""MAA2C: the plain network, unmasked acting and loss, what the env does with invalid actions, and short
runs (determinism, resume, test, config, CLI)."""

import json

import numpy as np
import pandas as pd
import pytest
import torch
from algo_test_helpers import same

from repro import runs
from repro.algos import evaluate, ma2c, maa2c
from repro.algos.config import MAA2CConfig
from repro.algos.evaluate import EpisodeBuffer, policy_generator, run_episode
from repro.cli import main
from repro.sim import Scene, make_env, rules
from repro.sim.scene import cav

EPISODES, EVAL_EVERY = 24, 8
AB0, BC1, KB0 = ("a", "b", 0), ("b", "c", 1), ("k", "b", 0)


def cfg_(**kw):
    return MAA2CConfig(**{"mode": "easy", "episodes": EPISODES, "eval_every": EVAL_EVERY, **kw})


def same_run(a, b) -> bool:
    ca, cb = (torch.load(d / runs.CHECKPOINT, weights_only=True) for d in (a, b))
    timing = {"wall_time_s"}
    return (all((a / f).read_bytes() == (b / f).read_bytes() for f in (runs.TRAIN_CSV, runs.EVALS_CSV))
            and same({k: v for k, v in ca.items() if k not in timing}, {k: v for k, v in cb.items() if k not in timing})
            and same(torch.load(a / runs.MODEL, weights_only=True), torch.load(b / runs.MODEL, weights_only=True)))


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
    env = ma2c.make_train_env(cfg)
    learner = maa2c.MAA2C(cfg)
    run_episode(env, learner.policy, policy_generator(0, 1), 3, n_cav=3, buffer=buf)
    obs, _, actions, returns = ma2c.episode_batch(buf, cfg)
    logits, values = learner.net(obs)  # no mask
    expected, _ = ma2c.a2c_loss(logits, values, actions, returns, cfg.entropy_coef, cfg.value_coef)
    loss, _ = learner.update(buf)
    assert loss == pytest.approx(float(expected.detach()), rel=1e-6)


def test_a_training_episode_executes_actions_the_mask_forbids():
    cfg = cfg_(reward="global")
    env, buf, learner = ma2c.make_train_env(cfg), EpisodeBuffer(3), maa2c.MAA2C(cfg)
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


# --- short runs -------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return maa2c.train(cfg_(), tmp_path_factory.mktemp("ref") / runs.run_id(cfg_()), progress=False)


def test_run_directory(reference):
    m = runs.read_manifest(reference)
    assert m["status"] == "complete" and m["config"]["algo"] == "maa2c" and m["config"]["reward"] == "global"
    assert m["run_id"] == reference.name and reference.name.startswith("maa2c-easy-global-wc200-s0-")
    tr = pd.read_csv(reference / runs.TRAIN_CSV)
    assert list(tr["episode"]) == list(range(EPISODES)) and np.isfinite(tr[["loss", "entropy"]].to_numpy()).all()
    assert (tr["interventions"] == 0).all()
    assert list(pd.read_csv(reference / runs.EVALS_CSV)["train_episode"]) == [8] * 3 + [16] * 3 + [24] * 3


def test_same_seed_same_run_no_global_rng_and_other_seed_differs(reference, tmp_path):
    torch_state, np_state = torch.random.get_rng_state(), np.random.get_state()
    again = maa2c.train(cfg_(), tmp_path / "again", progress=False)
    assert torch.equal(torch.random.get_rng_state(), torch_state)
    assert all(np.array_equal(a, b) for a, b in zip(np.random.get_state(), np_state, strict=True))
    assert same_run(reference, again)
    other = maa2c.train(cfg_(seed=1), tmp_path / "other", progress=False)
    assert (other / runs.EVALS_CSV).read_bytes() != (reference / runs.EVALS_CSV).read_bytes()


def test_interrupted_and_resumed_run_is_bit_identical(reference, tmp_path):
    d = tmp_path / reference.name
    maa2c.train(cfg_(), d, progress=False, stop_after=12)  # checkpoint at 8, episodes 8-11 lost
    assert not runs.is_trained(d)
    maa2c.train(cfg_(), d, progress=False)
    assert same_run(reference, d)


def test_test_run_dispatches_on_the_manifest(reference):
    summary = evaluate.test_run(reference, progress=False)
    assert summary["episodes"] == 30 and summary["run_id"] == reference.name
    assert summary == json.loads((reference / runs.TEST_JSON).read_text())


def test_curriculum_parent_must_be_maa2c(reference, tmp_path):
    cfg = cfg_(episodes=2, eval_every=2, init_from=str(reference))
    start = ma2c.init_network(cfg, maa2c.ActorCritic).state_dict()
    final = torch.load(reference / runs.MODEL, weights_only=True)
    assert all(torch.equal(start[k], final[k]) for k in final)
    ma2c_parent = ma2c.train(ma2c.TrainConfig(mode="easy", episodes=2, eval_every=2), tmp_path / "p", progress=False)
    with pytest.raises(ValueError, match="has no maa2c weights"):
        maa2c.train(cfg_(init_from=str(ma2c_parent)), tmp_path / "c", progress=False)


# --- config, ids, CLI -----------------------------------------------------------------------------------
def test_config_defaults_and_errors():
    cfg = MAA2CConfig()
    assert (cfg.algo, cfg.reward, cfg.tn, cfg.episodes, cfg.lr, cfg.rms_eps) == ("maa2c", "global", None, 20000,
                                                                                5e-4, 1e-5)
    for kwargs, words in [({"tn": 8}, "tn must be None"), ({"algo": "ma2c"}, "unknown algo"),
                          ({"mode": "x"}, "unknown mode"), ({"rms_eps": 0}, "rms_eps"), ({"seed": 1.5}, "seed")]:
        with pytest.raises(ValueError, match=words) as e:
            MAA2CConfig(**kwargs)
        assert "\n" not in str(e.value)


def test_benchmark_specs_resolve_to_exact_run_ids():
    from repro.experiments import registry

    for algo in registry.BENCHMARKS:
        spec = registry.benchmark(algo, "easy", 0)
        cfg = spec.train_config()
        assert cfg is not None and cfg.algo == algo and cfg.reward == "global" and cfg.tn is None
        assert spec.run_id == runs.run_id(cfg)
        assert type(cfg) is evaluate.algo_module(algo).TrainConfig


def test_cli_trains_and_evaluates_a_benchmark(tmp_path, capsys):
    d = tmp_path / "run"
    assert main(["train", "--algo", "maa2c", "--mode", "easy", "--episodes", "2", "--eval-every", "2",
                 "--run-dir", str(d)]) == 0
    assert runs.read_manifest(d)["config"]["algo"] == "maa2c"
    assert main(["eval", str(d), "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["episodes"] == 30
    assert main(["train", "--algo", "maa2c", "--clip-eps", "0.1", "--episodes", "1"]) == 2
    assert "does not apply" in capsys.readouterr().err
