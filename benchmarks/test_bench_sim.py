"""pytest-benchmark cases of the simulator (``tox -e bench``): one policy step of the Hard scene, all-IDLE
CAVs, on the fast backend (single env and batched; and with the safety supervisor at T_n = 8, the
supervised training loop's step), the highway backend and the stock highway-env reference.  Episodes that
end are reset outside the timed call, so every timed call is one step."""

from __future__ import annotations

import numpy as np
import pytest

from repro import envs
from repro.sim import make_env, make_vec_env
from repro.sim.highway_stock import StockHighwayMergeEnv
from repro.sim.rules import IDLE

MODE = "hard"


class _Stepper:
    """One env on seeded episodes; ``setup`` resets a finished episode, ``step`` is the timed call."""

    def __init__(self, env):
        self.env, self.seed, self.done = env, 0, True

    def setup(self):
        if self.done:
            self.env.reset(seed=self.seed)
            self.seed += 1
            self.idle = np.full(self.env.n_cav, IDLE)
            self.done = False

    def step(self):
        self.done = self.env.step(self.idle)[2]


def _bench_env(benchmark, env, rounds: int):
    stepper = _Stepper(env)
    stepper.setup()
    stepper.step()  # warm-up: numba load, first-call costs
    benchmark.pedantic(stepper.step, setup=stepper.setup, rounds=rounds, iterations=1, warmup_rounds=2)


@pytest.mark.benchmark(group="sim-step")
def test_fast_single_step(benchmark):
    _bench_env(benchmark, make_env(MODE, backend="fast"), rounds=2000)


@pytest.mark.benchmark(group="sim-step")
def test_fast_supervised_step_tn8(benchmark):
    _bench_env(benchmark, envs.make_env(MODE, backend="fast", tn=8, seed=0), rounds=2000)


@pytest.mark.benchmark(group="sim-step")
def test_highway_step(benchmark):
    _bench_env(benchmark, make_env(MODE, backend="highway"), rounds=200)


@pytest.mark.benchmark(group="sim-step")
def test_stock_highway_env_step(benchmark):
    _bench_env(benchmark, StockHighwayMergeEnv(MODE), rounds=20)


@pytest.mark.benchmark(group="sim-batched")
def test_fast_batched_step(benchmark):
    n_envs = 256
    vec = make_vec_env(n_envs, MODE)
    vec.reset(seed=0)
    idle = np.full((n_envs, vec.max_cav), IDLE)
    vec.step(idle)
    benchmark.extra_info["n_envs"] = n_envs
    benchmark.pedantic(vec.step, args=(idle,), rounds=50, iterations=1, warmup_rounds=2)
