"""Returns and advantages (repro.algos.returns): Monte-Carlo returns, GAE and ValueNorm by hand; the per-agent
batches are tests/algos/test_mappo_coded.py's."""

import math

import numpy as np
import pytest

from repro.algos.returns import VALUE_NORM_BETA, ValueNorm, discounted_returns, gae


def test_discounted_returns_per_agent_bootstrap_zero():
    r = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])  # (T=3, agents=2)
    g = discounted_returns(r, 0.5)
    assert np.array_equal(g, [[1 + 0 + 0.25, 0 + 0.5 + 0.25], [0 + 0.5, 1 + 0.5], [1, 1]])
    g99 = discounted_returns(np.ones((100, 1)), 0.99)
    assert g99[-1, 0] == 1.0 and math.isclose(g99[0, 0], (1 - 0.99**100) / 0.01, rel_tol=1e-12)


def test_gae_by_hand():
    r = np.array([[1.0], [2.0], [3.0]])
    v = np.array([[0.5], [1.0], [2.0]])
    g, lam = 0.9, 0.5
    d2 = 3.0 - 2.0  # terminal after the last step: V = 0
    d1 = 2.0 + g * 2.0 - 1.0
    d0 = 1.0 + g * 1.0 - 0.5
    a2, a1 = d2, d1 + g * lam * d2
    a0 = d0 + g * lam * a1
    np.testing.assert_allclose(gae(r, v, g, lam)[:, 0], [a0, a1, a2])
    # lambda = 1: the Monte-Carlo return minus V; lambda = 0: the one-step TD errors
    np.testing.assert_allclose(gae(r, v, g, 1.0), discounted_returns(r, g) - v)
    np.testing.assert_allclose(gae(r, v, g, 0.0)[:, 0], [d0, d1, d2])


def test_value_norm_debiased_running_moments():
    vn = ValueNorm()
    assert vn.stats() == (0.0, 0.1)  # nothing seen: mean 0, variance floor 1e-2
    vn.update(np.array([1.0, 3.0]))
    mean, std = vn.stats()
    assert mean == pytest.approx(2.0) and std == pytest.approx(1.0)  # debiased: the first batch's moments
    vn.update(np.array([5.0, 7.0]))
    b = VALUE_NORM_BETA
    m = (b * (1 - b) * 2 + (1 - b) * 6) / (b * (1 - b) + (1 - b))
    assert vn.stats()[0] == pytest.approx(m, rel=1e-9)
    x = np.array([0.3, -2.0])
    np.testing.assert_allclose(vn.denormalize(vn.normalize(x)), x)
    other = ValueNorm()
    other.load_state_dict(vn.state_dict())
    assert other.stats() == vn.stats()
