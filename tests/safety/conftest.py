"""Shared fixtures of the supervisor tests: hand-built scenes and states from seeded random rollouts."""

from __future__ import annotations

import numpy as np
import pytest

from repro.envs import make_env
from repro.sim import Scene

_STATES: dict = {}


def collect_states(mode: str, count: int, tn: int, seed: int = 0):
    """``count`` (state clone, proposed actions, last executed actions) tuples from seeded episodes of a
    uniformly random masked policy run under the supervisor with horizon ``tn``."""
    key = (mode, count, tn, seed)
    if key not in _STATES:
        env = make_env(mode, backend="fast", tn=tn)
        rng = np.random.default_rng([seed, 1])
        out, ep = [], 0
        while len(out) < count:
            _, info = env.reset(seed=1000 * seed + ep)
            ep += 1
            while True:
                a = np.array([rng.choice(np.flatnonzero(r)) for r in info["action_mask"]])
                out.append((env.traffic_state().clone(), a, env.last_executed.copy()))
                _, _, term, _, info = env.step(a)
                if term:
                    break
        _STATES[key] = out[:count]
    return _STATES[key]


@pytest.fixture
def states():
    return collect_states


@pytest.fixture
def scene_env():
    """``scene_env(vehicles, tn=8, last=None)``: a supervised fast env reset to a hand-built scene."""

    def make(vehicles, tn: int = 8, last=None, mode: str = "hard"):
        env = make_env(mode, backend="fast", tn=tn, seed=0)
        env.reset(scene=Scene(tuple(vehicles)))
        if last is not None:
            env.last_executed = np.asarray(last, np.int64)
        return env

    return make
