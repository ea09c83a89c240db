"""The merge task as BenchMARL / TorchRL see it (needs the interop extra: tox -e interop).

Agents padded to the density's largest CAV count and masked the TorchRL way, no action mask, our episode seeds,
the episode metrics of our protocol; the library's yaml defaults are the config's.
"""

import dataclasses

import numpy as np
import pytest
import torch

from repro.algos.config import BenchMARLMAPPOConfig
from repro.scenario import MAX_CAV_BY_LANES, N_ACTIONS

pytestmark = pytest.mark.interop


def task(mode="easy", **config):
    from repro.interop.merge_task import MergeTask

    return MergeTask(f"merge_{mode}", {"mode": mode, "lanes": 1, "reward": "global", "tn": None, "seed": 3,
                                       **config})


def test_the_config_defaults_are_benchmarls_own():
    """BenchMARLMAPPOConfig's defaults are BenchMARL 1.5.2's yaml defaults (experiment, MAPPO, MLP)."""
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    experiment, mappo, mlp = ExperimentConfig.get_from_yaml(), MappoConfig.get_from_yaml(), MlpConfig.get_from_yaml()
    cfg = BenchMARLMAPPOConfig()
    assert (cfg.lr, cfg.adam_eps, cfg.gamma, cfg.clip_grad_val) == \
        (experiment.lr, experiment.adam_eps, experiment.gamma, experiment.clip_grad_val) and experiment.clip_grad_norm
    assert (cfg.frames_per_batch, cfg.n_envs, cfg.minibatch_iters, cfg.minibatch_size) == (
        experiment.on_policy_collected_frames_per_batch, experiment.on_policy_n_envs_per_worker,
        experiment.on_policy_n_minibatch_iters, experiment.on_policy_minibatch_size)
    assert experiment.share_policy_params and mappo.share_param_critic and mappo.loss_critic_type == "l2"
    assert (cfg.clip_epsilon, cfg.entropy_coef, cfg.critic_coef, cfg.lmbda) == \
        (mappo.clip_epsilon, mappo.entropy_coef, mappo.critic_coef, mappo.lmbda)
    assert mlp.num_cells == [cfg.hidden, cfg.hidden] and mlp.activation_class is torch.nn.Tanh


def test_agents_are_padded_and_masked_without_an_action_mask():
    """Every possible CAV is in TorchRL's group; ``mask`` marks the episode's; no action_mask; the absent CAVs
    are padded (zero observation, the team's global reward, done with the episode: "black death"), their
    actions dropped."""
    t = task("medium")
    t.get_env_fun(1, False, 0, "cpu")()  # BenchMARL's test env first: its episodes are not the training log
    make = t.get_env_fun(2, False, 0, "cpu")
    env = make()
    k = MAX_CAV_BY_LANES[1]["medium"]
    assert env.group_map == {"cav": [f"cav_{i}" for i in range(k)]}
    assert "action_mask" not in env.observation_spec["cav"].keys() and t.action_mask_spec(env) is None
    assert env.observation_spec["cav", "observation"].shape == (k, 25)
    td = env.reset()
    n = int(td["cav", "mask"].sum())
    assert n == env._env.env.env.n_cav and 1 <= n <= k
    assert torch.all(td["cav", "observation"][n:] == 0)
    g = torch.Generator().manual_seed(0)
    steps = 0
    while True:
        td["cav", "action"] = torch.randint(0, N_ACTIONS, (k,), generator=g)
        td = env.step(td)["next"]
        steps += 1
        assert torch.all(td["cav", "observation"][n:] == 0) and torch.all(td["cav", "mask"][n:] == 0)
        assert torch.all(td["cav", "reward"] == td["cav", "reward"][0])  # the global reward, padded slots too
        assert torch.all(td["cav", "done"] == td["done"])  # every slot ends with the episode
        if td["done"]:
            break
    assert len(t.episodes) == 1 and t.episodes[0]["steps"] == steps and t.episodes[0]["n_cav"] == n
    assert set(t.episodes[0]) == {"n_cav", "steps", "return", "avg_speed", "crashed", "merged", "interventions"}


def test_episodes_are_seeded_ours_not_the_librarys():
    """Episode k of the i-th env built by one get_env_fun resets with SeedSequence([seed, i, k]): the envs of a
    SerialEnv differ from each other, and the same task config gives the same episodes."""
    from repro.envs import parallel_env

    def scenes(t):
        t.get_env_fun(1, False, 0, "cpu")()
        make = t.get_env_fun(3, False, 0, "cpu")
        return [make()._env.env.env.n_cav for _ in range(3)], t

    first, t = scenes(task("hard"))
    assert first == scenes(task("hard"))[0]
    ours = parallel_env("hard", seed=None)
    expected = []
    for i in range(3):
        ours.reset(seed=np.random.SeedSequence([3, i, 0]))
        expected.append(len(ours.agents))
    assert first == expected


def test_the_episode_metrics_are_our_protocols():
    """The adapter's episode row equals run_episode's for the same actions on the same episode."""
    from repro.algos.evaluate import run_episode
    from repro.envs import make_env
    from repro.interop.merge_task import PaddedMergeEnv

    class Fixed:  # the same action sequence for both
        def __init__(self):
            self.t = 0

        def act(self, obs, mask, u):
            self.t += 1
            return np.full(obs.shape[0], (self.t // 7) % N_ACTIONS, np.int64)

    from repro.envs import parallel_env

    rows = []
    padded = PaddedMergeEnv(parallel_env("easy", reward="global", seed=None), (5, 0), rows.append)
    padded.reset()
    policy = Fixed()
    while padded.agents:
        policy.t += 1
        padded.step({a: (policy.t // 7) % N_ACTIONS for a in padded.possible_agents})
    ref = run_episode(make_env("easy", reward="global"), Fixed(), torch.Generator().manual_seed(0),
                      np.random.SeedSequence([5, 0, 0]))
    assert rows[0] == {k: ref[k] for k in rows[0]}


def test_a_bad_config_fails_before_the_library_starts():
    with pytest.raises(ValueError, match="multiple of n_envs"):
        dataclasses.replace(BenchMARLMAPPOConfig(), frames_per_batch=1001)


@pytest.mark.parametrize("mode", ["easy", "hard"])
def test_the_padded_wrapper_is_torchrls_general_one_entry_for_entry(mode):
    """PaddedMergeWrapper's resets and steps equal TorchRL's PettingZooWrapper's on the same env (with the
    options the task used it with), through whole episodes with random actions, crashes and ends included."""
    from torchrl.envs import PettingZooWrapper

    from repro.interop.merge_task import PaddedMergeWrapper

    t = task(mode)
    fast = PaddedMergeWrapper(t.make_parallel_env(0, record=False))
    general = PettingZooWrapper(t.make_parallel_env(0, record=False), categorical_actions=True, use_mask=True,
                                done_on_any=False, return_state=True)
    assert fast.full_observation_spec == general.full_observation_spec
    assert fast.full_done_spec == general.full_done_spec and fast.full_reward_spec == general.full_reward_spec
    g = torch.Generator().manual_seed(1)
    ends = 0
    for _ in range(3):  # episodes
        a, b = fast.reset(), general.reset()
        assert set(a.keys(True, True)) == set(b.keys(True, True))
        for key in b.keys(True, True):
            assert torch.equal(a[key], b[key]) and a[key].dtype == b[key].dtype, key
        done = False
        while not done:
            action = torch.randint(0, N_ACTIONS, (len(fast.possible_agents),), generator=g)
            a = fast.step(a.set(("cav", "action"), action.clone()))["next"]
            b = general.step(b.set(("cav", "action"), action.clone()))["next"]
            assert set(a.keys(True, True)) == set(b.keys(True, True))
            for key in b.keys(True, True):
                assert torch.equal(a[key], b[key]) and a[key].dtype == b[key].dtype, key
            done = bool(b["done"])
            a, b = a.clone(), b.clone()
        ends += 1
    assert ends == 3
