"""The episode loop steps a merge env with ``advance`` and any other env with ``step``: the same metrics and
the same recorded transitions either way."""

from __future__ import annotations

import numpy as np
import pytest

from repro.algos.evaluate import EpisodeBuffer, obs_shape, policy_generator, run_episode
from repro.envs import make_env


class _StepOnly:
    """The env without its ``advance``: run_episode falls back to ``step`` and the info dicts."""

    def __init__(self, env):
        self.env = env

    def reset(self, **kw):
        return self.env.reset(**kw)

    def step(self, actions):
        return self.env.step(actions)


class _Uniform:
    def act(self, obs, mask, u):
        out = np.empty(len(obs), np.int64)
        for i, (row, ui) in enumerate(zip(mask, u, strict=True)):
            valid = np.flatnonzero(row)
            out[i] = valid[min(int(ui * len(valid)), len(valid) - 1)]
        return out


@pytest.mark.parametrize("mode,lanes,tn,stored", [("hard", 1, None, "executed"), ("hard", 1, 8, "proposed"),
                                                  ("medium", 2, 6, "executed")])
def test_advance_and_step_loops_agree(mode, lanes, tn, stored):
    for seed in range(3):
        rows, bufs = [], []
        for wrap in (lambda e: e, _StepOnly):
            env = wrap(make_env(mode, backend="fast", lanes=lanes, tn=tn))
            buf = EpisodeBuffer(8, obs=obs_shape(lanes))
            row = run_episode(env, _Uniform(), policy_generator(seed, 1), seed, buffer=buf, stored_action=stored)
            row.pop("supervisor_ms")  # a wall time
            rows.append(row)
            bufs.append(buf)
        assert rows[0] == rows[1]
        a, b = bufs
        assert a.steps == b.steps > 0 and a.n_cav == b.n_cav
        for name in ("obs", "mask", "actions", "rewards"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
