"""The small statistics behind curves and tables."""

import numpy as np
import pytest

from repro.experiments import stats


def test_trailing_mean_is_the_authors_smooth_window_10():
    x = np.arange(25, dtype=float) ** 1.5
    expected = [x[max(0, i - 9): i + 1].mean() for i in range(x.size)]
    np.testing.assert_allclose(stats.trailing_mean(x, 10), expected)
    assert stats.trailing_mean([], 10).size == 0
    np.testing.assert_allclose(stats.trailing_mean([1.0, 3.0], 10), [1.0, 2.0])


def test_mean_std_over_seeds_is_population_std_on_the_common_length():
    a, b, c = [1.0, 2.0, 3.0], [3.0, 4.0], [5.0, 6.0, 9.0]
    m, s = stats.mean_std_over_seeds([a, b, c])
    np.testing.assert_allclose(m, [3.0, 4.0])
    np.testing.assert_allclose(s, np.std([[1, 2], [3, 4], [5, 6]], axis=0))


def test_smoothed_band_smooths_first():
    curves = [np.arange(12.0), np.arange(12.0) * 2]
    m, _ = stats.smoothed_band(curves, 10)
    np.testing.assert_allclose(m, (stats.trailing_mean(curves[0]) + stats.trailing_mean(curves[1])) / 2)


def test_epoch_means_drop_the_incomplete_epoch():
    ep = np.arange(450)
    epoch, means = stats.epoch_means(ep, ep.astype(float), 200)
    np.testing.assert_array_equal(epoch, [1, 2])
    np.testing.assert_allclose(means, [99.5, 299.5])


def test_stratified_bootstrap():
    rng = np.random.default_rng(1)
    groups = [rng.random(30) < p for p in (0.1, 0.2, 0.3)]
    mean, lo, hi = stats.stratified_bootstrap_ci(groups, n_boot=2000)
    assert mean == pytest.approx(np.concatenate(groups).mean())
    assert lo <= mean <= hi and hi - lo < 0.3
    assert stats.stratified_bootstrap_ci(groups, n_boot=2000) == (mean, lo, hi)  # seeded
    assert stats.stratified_bootstrap_ci([np.zeros(30)] * 3) == (0.0, 0.0, 0.0)
    assert all(np.isnan(v) for v in stats.stratified_bootstrap_ci([]))


def test_outside():
    assert stats.outside(0.1, 0.0, 0.05) and not stats.outside(0.05, 0.0, 0.05)


# --- DECISIONS.md §2 (revised): seed-to-seed variance inside the interval --------------------------------
def test_hierarchical_ci_contains_the_seed_spread_the_stratified_one_ignores():
    a, b = np.zeros(30), np.ones(30)  # two seeds that disagree completely, no noise within either
    mean, lo, hi = stats.stratified_bootstrap_ci([a, b])
    assert (mean, lo, hi) == (0.5, 0.5, 0.5)  # within-seed resampling sees no variance at all
    mean, lo, hi = stats.hierarchical_bootstrap_ci([a, b])
    # half the resamples draw the same seed twice: the interval reaches both seeds' values
    assert (mean, lo, hi) == (0.5, 0.0, 1.0)


def test_hierarchical_ci_is_repeatable_and_degenerate_on_constants():
    rng = np.random.default_rng(3)
    groups = [rng.normal(size=30), rng.normal(1, size=30), rng.normal(2, size=25)]
    assert stats.hierarchical_bootstrap_ci(groups) == stats.hierarchical_bootstrap_ci(groups)
    assert stats.hierarchical_bootstrap_ci(groups, seed=1) != stats.hierarchical_bootstrap_ci(groups)
    assert stats.hierarchical_bootstrap_ci([np.full(30, 2.0)] * 3) == (2.0, 2.0, 2.0)
    assert all(np.isnan(stats.hierarchical_bootstrap_ci([])))


def test_hierarchical_ci_of_unequal_seeds_uses_only_each_seeds_own_episodes():
    # padding must never be drawn: a seed of 2 episodes (value 5) beside one of 40 (value 1)
    _, lo, hi = stats.hierarchical_bootstrap_ci([np.full(2, 5.0), np.ones(40)], n_boot=2000)
    assert lo == 1.0 and hi == 5.0


def test_zero_event_upper_bound_is_the_exact_one_sided_bound():
    assert stats.zero_event_upper_bound(90) == pytest.approx(0.03273, abs=1e-5)
    assert stats.zero_event_upper_bound(30) == pytest.approx(0.09503, abs=1e-5)
    assert stats.zero_event_upper_bound(1) == pytest.approx(0.95)
    # the bound is where 0 events in n trials has probability 0.05
    assert (1 - stats.zero_event_upper_bound(90)) ** 90 == pytest.approx(0.05)
    assert np.isnan(stats.zero_event_upper_bound(0))


def test_distinct_outcomes_keep_the_first_of_identical_seeds():
    assert stats.distinct_outcomes([b"x", b"y", b"x"]) == [0, 1]
    assert stats.distinct_outcomes([b"x"] * 3) == [0]
    assert stats.distinct_outcomes([]) == []


def test_hierarchical_bootstrap_means_is_the_tables_two_level_bootstrap():
    import numpy as np

    from repro.experiments.stats import hierarchical_bootstrap_ci, hierarchical_bootstrap_means, percentile_interval

    rng = np.random.default_rng(3)
    speeds = [rng.normal(24 + 0.5 * k, 1.0, 40) for k in range(4)]  # seeds with their own means: level 1 matters
    crashed = [(rng.random(40) < p).astype(float) for p in (0.0, 0.05, 0.1, 0.3)]
    for groups in (speeds, crashed):  # continuous (resampled episodes) and 0/1 (binomial sums) seeds
        mean, lo, hi = hierarchical_bootstrap_ci(groups, n_boot=20_000)
        boot = hierarchical_bootstrap_means(groups, n_boot=20_000, seed=1)
        blo, bhi = percentile_interval(boot)
        width = hi - lo
        assert abs(boot.mean() - mean) < 0.02 * width and abs(blo - lo) < 0.05 * width and abs(bhi - hi) < 0.05 * width
    twice = [hierarchical_bootstrap_means(speeds, 100, seed=5) for _ in range(2)]
    assert np.array_equal(*twice)
    one = hierarchical_bootstrap_means([np.full(10, 2.0)], 50)
    assert np.all(one == 2.0)


def test_clopper_pearson_bounds():
    from repro.experiments.stats import clopper_pearson, zero_event_upper_bound

    lo, hi = clopper_pearson(0, 1500)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 1500))  # two-sided: alpha/2 at the bound
    assert clopper_pearson(0, 90, alpha=0.10)[1] == pytest.approx(zero_event_upper_bound(90))
    lo, hi = clopper_pearson(5, 100)  # the textbook interval of 5 / 100: [0.0164, 0.1128]
    assert lo == pytest.approx(0.0164, abs=1e-4) and hi == pytest.approx(0.1128, abs=1e-4)
    assert clopper_pearson(100, 100)[1] == 1.0
