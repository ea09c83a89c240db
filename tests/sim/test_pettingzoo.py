"""The PettingZoo view: PettingZoo's own API test on every road and density, with and without the supervisor,
and the per-agent values equal to the MergeEnv's."""

import warnings

import numpy as np
import pytest

with warnings.catch_warnings():  # pettingzoo.test imports its deprecated environment-creation module
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import parallel_api_test

from repro.envs import make_env, parallel_env
from repro.scenario import CAV_COLOR, rgb255
from repro.sim import rules
from repro.sim.pettingzoo_env import MergeParallelEnv
from repro.sim.road import BC0, BC1, LANES
from repro.sim.scene import MAX_CAV_BY_LANES, MAX_VEHICLES_BY_LANES, Scene, cav, hdv

# the only warning parallel_api_test may give: an episode has fewer CAVs than the density's largest count, so
# some possible_agents never appear (they are neither terminated nor truncated)
ABSENT = "No agents present but not all possible_agents are terminated or truncated"


@pytest.mark.parametrize("tn", [None, 8], ids=["bs", "tn8"])
@pytest.mark.parametrize("lanes", [1, 2])
@pytest.mark.parametrize("mode", ["easy", "medium", "hard"])
def test_parallel_api_test(mode, lanes, tn):
    env = parallel_env(mode, lanes=lanes, tn=tn)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=8)  # sets max_cycles = 8: the episodes end by truncation
    assert [str(w.message) for w in caught if str(w.message) != ABSENT] == []
    env.close()


def test_agents_spaces_and_values_are_the_merge_envs():
    pz = parallel_env("hard", tn=None, seed=None)
    ref = make_env("hard")
    obs, infos = pz.reset(seed=7)
    ref_obs, ref_info = ref.reset(seed=7)
    n = ref.n_cav
    assert pz.possible_agents == [f"cav_{i}" for i in range(MAX_CAV_BY_LANES[1]["hard"])]
    assert pz.agents == [f"cav_{i}" for i in range(n)] and set(obs) == set(infos) == set(pz.agents)
    for i, a in enumerate(pz.agents):
        assert obs[a].dtype == np.float32 and obs[a].shape == (5, 5) and (obs[a] == ref_obs[i]).all()
        assert pz.observation_space(a) is pz.observation_space("cav_0") and pz.observation_space(a).contains(obs[a])
        assert pz.action_space(a).n == rules.N_ACTIONS
        assert infos[a]["action_mask"].dtype == np.int8
        assert infos[a]["action_mask"].tolist() == ref_info["action_mask"][i].astype(int).tolist()
    rng = np.random.default_rng(0)
    for _ in range(5):
        acts = np.array([rng.choice(np.flatnonzero(infos[a]["action_mask"])) for a in pz.agents])
        obs, rew, term, trunc, infos = pz.step(dict(zip(pz.agents, acts.tolist(), strict=True)))
        ref_obs, ref_rew, _, _, ref_info = ref.step(acts)
        for i, a in enumerate(pz.agents):
            assert (obs[a] == ref_obs[i]).all() and rew[a] == ref_rew[i]
            assert infos[a]["agent_reward"] == ref_info["agent_rewards"][i]
            assert infos[a]["executed_action"] == acts[i] and not infos[a]["replaced"]
            assert term[a] is False and trunc[a] is False
    assert pz.state().shape == (MAX_VEHICLES_BY_LANES[1]["hard"], 6)
    x = ref.arrays()[0]
    assert pz.state()[: ref.n, 1].tolist() == pytest.approx((x[: ref.n] / 150.0).tolist(), rel=1e-6)
    assert not pz.state()[ref.n :].any() and pz.state()[:, 5].sum() == n


def test_global_reward_and_two_lanes():
    pz = parallel_env("medium", lanes=2, reward="global")
    obs, _ = pz.reset(seed=3)
    assert all(o.shape == (8, 5) for o in obs.values())
    _, rew, _, _, infos = pz.step(dict.fromkeys(pz.agents, rules.IDLE))
    assert len(set(rew.values())) == 1 and next(iter(rew.values())) == next(iter(infos.values()))["global_reward"]


def test_supervisor_replacements_are_in_the_infos():
    pz = parallel_env("hard", tn=8)
    ref = make_env("hard", tn=8)
    _, infos = pz.reset(seed=1)
    ref.reset(seed=1)
    rng = np.random.default_rng(5)
    replaced = 0
    for _ in range(40):
        acts = np.array([rng.choice(np.flatnonzero(infos[a]["action_mask"])) for a in pz.agents])
        _, _, term, _, infos = pz.step(dict(zip(pz.agents, acts.tolist(), strict=True)))
        ref_info = ref.step(acts)[4]
        got = [infos[a]["executed_action"] for a in infos]
        assert got == ref_info["executed_actions"].tolist()
        assert [infos[a]["replaced"] for a in infos] == ref_info["interventions"].tolist()
        assert [infos[a]["proposed_action"] for a in infos] == acts.tolist()
        replaced += sum(infos[a]["replaced"] for a in infos)
        if any(term.values()):
            break
    assert replaced > 0  # random proposals in Hard traffic: the supervisor steps in


def test_crash_terminates_every_agent():
    # a CAV at 30 m/s 10 m before the obstacle that closes the merge section
    scene = Scene((cav(("b", "c", 1), 88.0, 30.0, 30.0), cav(("b", "c", 0), 20.0, 25.0)))
    pz = MergeParallelEnv(make_env("easy"))  # the view of any merge env
    pz.reset(options={"scene": scene})
    for _ in range(5):
        _, rew, term, trunc, infos = pz.step(dict.fromkeys(pz.agents, rules.IDLE))
        if term["cav_0"]:
            break
    assert term == {"cav_0": True, "cav_1": True} and trunc == {"cav_0": False, "cav_1": False}
    assert infos["cav_0"]["crashed"] and not infos["cav_1"]["crashed"] and rew["cav_0"] < -100
    assert pz.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        pz.step({})


def test_time_limit_is_terminal_and_max_cycles_truncates():
    scene = Scene((cav(("b", "c", 0), 0.0, 25.0), hdv(("a", "b", 0), 100.0, 25.0)))
    pz = parallel_env("easy")
    pz.reset(options={"scene": scene})
    for t in range(1, 101):
        _, _, term, trunc, _ = pz.step({"cav_0": rules.IDLE})
        assert term["cav_0"] == (t == 100) and trunc["cav_0"] is False
    short = parallel_env("easy", max_cycles=3)
    short.reset(options={"scene": scene})
    for _ in range(3):
        _, _, term, trunc, _ = short.step({"cav_0": rules.IDLE})
    assert trunc == {"cav_0": True} and term == {"cav_0": False} and short.agents == []


def test_bad_actions_and_agents_are_rejected():
    pz = parallel_env("medium")
    pz.reset(seed=0, options={"n_cav": 2})
    with pytest.raises(ValueError, match="missing actions"):
        pz.step({"cav_0": 1})
    with pytest.raises(ValueError, match="not in the episode"):
        pz.step({"cav_0": 1, "cav_1": 1, "cav_3": 1})
    with pytest.raises(KeyError, match="unknown agent"):
        pz.action_space("hdv_0")


def test_render_is_the_merge_envs_frame():
    scene = Scene((cav(LANES[BC0].index, 50, 25), hdv(LANES[BC1].index, 30, 25)))
    pz = parallel_env("easy")
    pz.reset(options={"scene": scene})
    frame = pz.render()
    assert frame.shape == (120, 600, 3) and frame.dtype == np.uint8
    assert tuple(frame[45, 300]) == rgb255(CAV_COLOR)  # the CAV at (370, 0), centre of the view, in the CAVs' colour
    assert parallel_env("easy", render_mode=None).render() is None
    pz.close()
