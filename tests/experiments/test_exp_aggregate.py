"""rliable-style aggregates: IQM, probability of improvement, their stratified bootstrap CIs."""

import numpy as np
import pytest

from repro.experiments import aggregate


def test_iqm_is_the_mean_of_the_middle_half():
    x = np.array([10.0, 1, 2, 3, 4, 5, 6, 7, 8, -50])  # n = 10: 2 cut from each end
    assert aggregate.iqm([x]) == pytest.approx(np.mean([2, 3, 4, 5, 6, 7]))
    assert aggregate.iqm([np.arange(8.0)]) == pytest.approx(np.mean([2, 3, 4, 5]))  # 8 // 4 = 2 cut
    assert aggregate.iqm([np.array([3.0, 1.0, 2.0])]) == pytest.approx(2.0)  # n = 3: nothing cut
    # tasks are pooled: the IQM of all runs of all tasks
    assert aggregate.iqm([np.arange(4.0), np.arange(4.0, 8.0)]) == aggregate.iqm([np.arange(8.0)])
    with pytest.raises(ValueError, match="at least one run"):
        aggregate.iqm([np.array([])])


def test_probability_of_improvement_counts_ties_half():
    assert aggregate.probability_of_improvement([np.array([2.0, 3.0])], [np.array([1.0, 1.0])]) == 1.0
    assert aggregate.probability_of_improvement([np.zeros(4)], [np.zeros(3)]) == 0.5
    # pairs (x, y): (1,0) win, (1,2) loss, (2,0) win, (2,2) tie -> (2 + 0.5) / 4
    assert aggregate.probability_of_improvement([np.array([1.0, 2.0])], [np.array([0.0, 2.0])]) == 0.625
    # averaged over tasks
    p = aggregate.probability_of_improvement([np.array([1.0]), np.array([0.0])], [np.array([0.0]), np.array([1.0])])
    assert p == 0.5
    with pytest.raises(ValueError, match="tasks"):
        aggregate.probability_of_improvement([np.ones(2)], [np.ones(2), np.ones(2)])


def test_bootstrap_iqm_interval():
    rng = np.random.default_rng(0)
    x = rng.normal(5.0, 1.0, size=10)
    est, lo, hi = aggregate.stratified_bootstrap("iqm", [x], n_boot=2000)
    assert est == aggregate.iqm([x]) and lo < est < hi and 3.5 < lo and hi < 6.5
    assert aggregate.stratified_bootstrap("iqm", [x], n_boot=2000) == (est, lo, hi)  # seeded
    assert aggregate.stratified_bootstrap("iqm", [x], n_boot=2000, seed=1) != (est, lo, hi)
    assert aggregate.stratified_bootstrap("iqm", [np.full(10, 2.5)]) == (2.5, 2.5, 2.5)


def test_bootstrap_is_stratified_by_task():
    """Resampling within tasks: every resample keeps 10 runs of each task, so a pooled IQM of two tasks whose
    scores never overlap (0-9 and 100-109) stays between them, and its interval is narrower than if runs
    were drawn from the pool (which would sometimes draw 20 runs of one task)."""
    a, b = np.arange(10.0), np.arange(100.0, 110.0)
    est, lo, hi = aggregate.stratified_bootstrap("iqm", [a, b], n_boot=4000)
    assert est == aggregate.iqm([np.concatenate([a, b])])
    assert 5 < lo < est < hi < 104
    pooled = np.concatenate([a, b])
    rng = np.random.default_rng(0)
    unstratified = [aggregate.iqm([pooled[rng.integers(0, 20, 20)]]) for _ in range(4000)]
    assert hi - lo < np.subtract(*np.quantile(unstratified, [0.975, 0.025]))


def test_bootstrap_probability_of_improvement():
    better, worse = np.arange(10.0) + 20, np.arange(10.0)
    assert aggregate.stratified_bootstrap("probability_of_improvement", [better], [worse]) == (1.0, 1.0, 1.0)
    rng = np.random.default_rng(3)
    x, y = rng.normal(1.0, 1.0, 10), rng.normal(0.0, 1.0, 10)
    est, lo, hi = aggregate.stratified_bootstrap("probability_of_improvement", [x], [y], n_boot=2000)
    assert est == aggregate.probability_of_improvement([x], [y]) and 0 <= lo < est < hi <= 1
    # the estimate of Y over X is the complement
    rev = aggregate.stratified_bootstrap("probability_of_improvement", [y], [x], n_boot=2000)
    assert rev[0] == pytest.approx(1 - est)


def test_bad_arguments():
    with pytest.raises(ValueError, match="n_boot"):
        aggregate.stratified_bootstrap("iqm", [np.ones(3)], n_boot=0)
    with pytest.raises(ValueError, match="alpha"):
        aggregate.stratified_bootstrap("iqm", [np.ones(3)], alpha=1.0)
    with pytest.raises(ValueError, match="unknown statistic 'median'"):
        aggregate.stratified_bootstrap("median", [np.ones(3)])
