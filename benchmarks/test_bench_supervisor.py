"""pytest-benchmark case of the safety supervisor (``tox -e bench``): one decision of the numba kernel
(priorities, every prediction, margins) on Hard states at T_n = 8, cycling through 500 states collected
from seeded episodes of a uniformly random masked policy under the supervisor (see repro.safety.bench).
Target: <= 0.2 ms mean on one core (the authors' Python supervisor: 28.13 ms, paper Table II)."""

from __future__ import annotations

import numpy as np
import pytest

from repro.safety.bench import collect_states
from repro.safety.supervisor import Workspace, draw_noise, run_kernel

MODE, TN, STATES = "hard", 8, 500


@pytest.mark.benchmark(group="supervisor")
def test_supervisor_decision_hard_tn8(benchmark):
    samples = collect_states(MODE, TN, STATES)
    rng = np.random.default_rng(0)
    calls = [(s, a, last, *draw_noise(rng, s.n_cav, s.n, s.f.shape[1])) for s, a, last in samples]
    ws = Workspace(max(s.f.shape[1] for s, *_ in calls), 6)
    it = iter(range(10**9))

    def decide_one():
        s, a, last, sigma, gain = calls[next(it) % len(calls)]
        run_kernel(s, a, last, TN, sigma, gain, ws)

    for _ in range(len(calls)):  # warm-up: numba load, caches
        decide_one()
    benchmark.extra_info.update({"mode": MODE, "tn": TN, "states": STATES, "paper_ms": 28.13})
    benchmark.pedantic(decide_one, rounds=5 * STATES, iterations=1, warmup_rounds=0)
