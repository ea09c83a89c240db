"""repro.envs: an env with its supervisor, composed from the scenario's factory and a supervisor object."""

import numpy as np
import pytest

from repro import sim
from repro.envs import make_env, parallel_env
from repro.safety import LegacySupervisor, PaperSupervisor, make_supervisor
from repro.sim.pettingzoo_env import MergeParallelEnv


@pytest.mark.parametrize("backend", ["fast", "highway"])
def test_the_horizon_and_mode_make_the_envs_supervisor(backend):
    assert make_env("easy", backend=backend).supervisor is None and make_env("easy", backend=backend).tn is None
    paper = make_env("easy", backend=backend, tn=8)
    assert isinstance(paper.supervisor, PaperSupervisor) and (paper.tn, paper.supervisor.mode) == (8, "paper")
    legacy = make_env("easy", backend=backend, lanes=2, tn=3, supervisor_mode="legacy")
    assert isinstance(legacy.supervisor, LegacySupervisor) and (legacy.tn, legacy.lanes) == (3, 2)


def test_it_is_the_scenarios_env_handed_a_supervisor_object():
    """The same episode from repro.envs.make_env and from repro.sim.make_env given the supervisor object."""
    a = make_env("hard", tn=8, seed=0)
    b = sim.make_env("hard", supervisor=make_supervisor(8), seed=0)
    _, info_a = a.reset(seed=4)
    _, info_b = b.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(20):
        actions = np.array([rng.choice(np.flatnonzero(m)) for m in info_a["action_mask"]])
        out_a, out_b = a.step(actions), b.step(actions)
        info_a, info_b = out_a[4], out_b[4]
        np.testing.assert_array_equal(out_a[0], out_b[0])
        np.testing.assert_array_equal(info_a["executed_actions"], info_b["executed_actions"])
        if out_a[2]:
            break
    assert a.rng.bit_generator.state == b.rng.bit_generator.state


def test_each_env_gets_its_own_supervisor():
    a, b = make_env("easy", tn=3), make_env("easy", tn=3)
    assert a.supervisor is not b.supervisor


def test_bad_horizon_and_mode_are_one_line_errors():
    from repro.scenario import TN_MAX

    for tn in (0, TN_MAX + 1, 100_000):
        message = rf"tn \(supervisor horizon\) must be 1 to {TN_MAX} policy steps, got {tn}"
        with pytest.raises(ValueError, match=message):
            make_env("easy", tn=tn)
    with pytest.raises(ValueError, match="unknown supervisor_mode 'authors'; choose 'paper' or 'legacy'"):
        make_env("easy", supervisor_mode="authors")  # checked without a supervisor too


def test_parallel_env_wraps_the_composed_env():
    pz = parallel_env("medium", lanes=2, tn=8, supervisor_mode="legacy", max_cycles=5, render_mode=None)
    assert isinstance(pz, MergeParallelEnv) and pz.max_cycles == 5 and pz.render_mode is None
    assert (pz.env.lanes, pz.env.tn, pz.env.supervisor.mode) == (2, 8, "legacy")
