"""Bootstrap confidence intervals: deterministic, sensible on simple samples."""

import math

import numpy as np
import pytest

from repro.algos.stats import bootstrap_ci, mean_ci


def test_fixed_seed_is_deterministic_and_seed_matters():
    x = np.random.default_rng(1).normal(size=90)
    assert bootstrap_ci(x) == bootstrap_ci(x)
    assert bootstrap_ci(x, seed=1) != bootstrap_ci(x, seed=0)


def test_interval_brackets_the_mean_and_shrinks_with_alpha():
    x = np.random.default_rng(2).normal(3.0, 1.0, size=200)
    lo, hi = bootstrap_ci(x)
    assert lo < x.mean() < hi
    # ~ 1.96 * sd / sqrt(n) half-width
    assert abs((hi - lo) / 2 - 1.96 * x.std() / math.sqrt(x.size)) < 0.05
    lo90, hi90 = bootstrap_ci(x, alpha=0.10)
    assert lo < lo90 < hi90 < hi


def test_degenerate_and_empty_samples():
    assert bootstrap_ci([0, 0, 0]) == (0.0, 0.0)
    assert mean_ci([1.0, 1.0]) == {"mean": 1.0, "ci_low": 1.0, "ci_high": 1.0}
    lo, hi = bootstrap_ci([])
    assert math.isnan(lo) and math.isnan(hi)
    with pytest.raises(ValueError):
        bootstrap_ci([1.0], alpha=0.0)
