"""gymnasium's ``check_env`` on ``repro/Merge-v0``: every mode, one and two through lanes, both backends, with
and without the safety supervisor.  The checker steps two envs reset with the same seed and requires equal
infos, so no wall-clock value may be in ``info`` (the supervisor's decision time is ``env.supervisor_ms``)."""

import warnings

import gymnasium
import pytest
from gymnasium.utils.env_checker import check_env

import repro.sim  # noqa: F401 - registers repro/Merge-v0
from repro.safety import make_supervisor
from repro.scenario import LANE_COUNTS, MODES


def _check(mode: str, lanes: int, backend: str, tn: int | None) -> None:
    env = gymnasium.make("repro/Merge-v0", mode=mode, backend=backend, lanes=lanes,
                         supervisor=make_supervisor(tn)).unwrapped
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")  # unbounded Box is intended (unclipped)
        check_env(env, skip_render_check=True)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    assert (env.supervisor_ms > 0.0) == (tn is not None)  # the timing readers' value, outside info
    env.close()


@pytest.mark.parametrize("tn", [None, 3])
@pytest.mark.parametrize("lanes", LANE_COUNTS)
@pytest.mark.parametrize("mode", MODES)
def test_check_env_fast_backend(mode, lanes, tn):
    _check(mode, lanes, "fast", tn)


@pytest.mark.parametrize("tn", [None, 3])
@pytest.mark.parametrize("lanes", LANE_COUNTS)
@pytest.mark.parametrize("mode", MODES)
def test_check_env_highway_backend(mode, lanes, tn):
    _check(mode, lanes, "highway", tn)
