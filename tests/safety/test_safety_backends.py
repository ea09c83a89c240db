"""The supervisor predicts with the fast dynamics on either backend's exported state, so the two backends
take the same decisions on the same (parity-equal) states."""

from __future__ import annotations

import numpy as np
import pytest

from repro.envs import make_env


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_both_backends_take_the_same_decisions(seed):
    fast = make_env("hard", backend="fast", tn=8)
    highway = make_env("hard", backend="highway", tn=8)
    _, info_f = fast.reset(seed=seed)
    _, info_h = highway.reset(seed=seed)
    rng = np.random.default_rng([seed, 3])
    for _ in range(100):
        a = np.array([rng.choice(np.flatnonzero(r)) for r in info_f["action_mask"]])
        _, _, term_f, _, info_f = fast.step(a)
        _, _, term_h, _, info_h = highway.step(a)
        np.testing.assert_array_equal(info_f["executed_actions"], info_h["executed_actions"])
        assert term_f == term_h
        if term_f:
            break
    assert fast.rng.bit_generator.state == highway.rng.bit_generator.state
