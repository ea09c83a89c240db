"""repro.stats: curves, intervals, run aggregates, the verdict rules (DECISIONS.md §2, §7)."""

import math

import numpy as np
import pytest

from repro import stats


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


# --- DECISIONS.md §2 (revised): seed-to-seed variance inside the interval --------------------------------
def _hier_ci(groups, n_boot=10_000, seed=0):
    boot = stats.hierarchical_bootstrap_means(groups, n_boot, seed)
    return stats.pooled_mean(groups), *stats.percentile_interval(boot)


def test_hierarchical_ci_contains_the_seed_spread():
    a, b = np.zeros(30), np.ones(30)  # two seeds that disagree completely, no noise within either
    # a quarter of the resamples draw seed a twice, a quarter b twice: the interval reaches both seeds' values
    assert _hier_ci([a, b]) == (0.5, 0.0, 1.0)


def test_hierarchical_ci_is_repeatable_and_degenerate_on_constants():
    rng = np.random.default_rng(3)
    groups = [rng.normal(size=30), rng.normal(1, size=30), rng.normal(2, size=25)]
    assert _hier_ci(groups) == _hier_ci(groups)
    assert _hier_ci(groups, seed=1) != _hier_ci(groups)
    assert _hier_ci([np.full(30, 2.0)] * 3) == (2.0, 2.0, 2.0)
    assert all(np.isnan(_hier_ci([])))


def test_hierarchical_ci_of_unequal_seeds_uses_only_each_seeds_own_episodes():
    # a seed of 2 episodes (value 5) beside one of 40 (value 1): the pooled mean of a resample lies in [1, 5]
    _, lo, hi = _hier_ci([np.full(2, 5.0), np.ones(40)], n_boot=2000)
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


def _naive_two_level(groups, n_boot, rng):
    """The two-level bootstrap written out resample by resample (the definition, slow): seeds with replacement,
    then each drawn seed's episodes with replacement, the mean of every drawn episode."""
    out = np.empty(n_boot)
    for b in range(n_boot):
        drawn = [groups[j] for j in rng.integers(0, len(groups), len(groups))]
        out[b] = np.concatenate([g[rng.integers(0, g.size, g.size)] for g in drawn]).mean()
    return out


def test_hierarchical_bootstrap_means_follows_the_definition():
    rng = np.random.default_rng(3)
    speeds = [rng.normal(24 + 0.5 * k, 1.0, 40) for k in range(4)]  # seeds with their own means: level 1 matters
    crashed = [(rng.random(40) < p).astype(float) for p in (0.0, 0.05, 0.1, 0.3)]
    for groups in (speeds, crashed):  # continuous (the compiled resampled sums) and 0/1 (binomial sums) seeds
        ref = _naive_two_level(groups, 20_000, np.random.default_rng(0))
        boot = stats.hierarchical_bootstrap_means(groups, n_boot=20_000, seed=1)
        (lo, hi), (blo, bhi) = stats.percentile_interval(ref), stats.percentile_interval(boot)
        width = hi - lo
        assert abs(boot.mean() - ref.mean()) < 0.02 * width and abs(blo - lo) < 0.05 * width \
            and abs(bhi - hi) < 0.05 * width
        assert abs(boot.std() - ref.std()) < 0.03 * ref.std()
    twice = [stats.hierarchical_bootstrap_means(speeds, 100, seed=5) for _ in range(2)]
    assert np.array_equal(*twice)
    one = stats.hierarchical_bootstrap_means([np.full(10, 2.0)], 50)
    assert np.all(one == 2.0)


def test_the_compiled_resampled_sums_do_not_depend_on_the_thread_count():
    """SplitMix64 is a counter, so the parallel loop's sums equal one thread's (numba.set_num_threads)."""
    import numba

    from repro.bootstrap_kernel import resample_sums

    values = np.random.default_rng(2).normal(size=137)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = resample_sums(values, 999, np.uint64(2 ** 63 - 7))
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = resample_sums(values, 999, np.uint64(2 ** 63 - 7))
    finally:
        numba.set_num_threads(before)
    assert np.array_equal(one, many)
    # sum b starts at output b * ceil(n / 2) of the stream: sum 0 of a doubled count is sum 0 of the single count
    assert resample_sums(values, 2, np.uint64(5))[0] == resample_sums(values, 1, np.uint64(5))[0]


def test_clopper_pearson_bounds():
    lo, hi = stats.clopper_pearson(0, 1500)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 1500))  # two-sided: alpha/2 at the bound
    assert stats.clopper_pearson(0, 90, alpha=0.10)[1] == pytest.approx(stats.zero_event_upper_bound(90))
    lo, hi = stats.clopper_pearson(5, 100)  # the textbook interval of 5 / 100: [0.0164, 0.1128]
    assert lo == pytest.approx(0.0164, abs=1e-4) and hi == pytest.approx(0.1128, abs=1e-4)
    assert stats.clopper_pearson(100, 100)[1] == 1.0


# --- the one-level bootstrap of a run's test summary
def test_fixed_seed_is_deterministic_and_seed_matters():
    x = np.random.default_rng(1).normal(size=90)
    assert stats.bootstrap_ci(x) == stats.bootstrap_ci(x)
    assert stats.bootstrap_ci(x, seed=1) != stats.bootstrap_ci(x, seed=0)


def test_interval_brackets_the_mean_and_shrinks_with_alpha():
    x = np.random.default_rng(2).normal(3.0, 1.0, size=200)
    lo, hi = stats.bootstrap_ci(x)
    assert lo < x.mean() < hi
    # ~ 1.96 * sd / sqrt(n) half-width
    assert abs((hi - lo) / 2 - 1.96 * x.std() / math.sqrt(x.size)) < 0.05
    lo90, hi90 = stats.bootstrap_ci(x, alpha=0.10)
    assert lo < lo90 < hi90 < hi


def test_degenerate_and_empty_samples():
    assert stats.bootstrap_ci([0, 0, 0]) == (0.0, 0.0)
    assert stats.mean_ci([1.0, 1.0]) == {"mean": 1.0, "ci_low": 1.0, "ci_high": 1.0}
    lo, hi = stats.bootstrap_ci([])
    assert math.isnan(lo) and math.isnan(hi)
    with pytest.raises(ValueError):
        stats.bootstrap_ci([1.0], alpha=0.0)


# --- run aggregates (rliable)
def test_iqm_is_the_mean_of_the_middle_half():
    x = np.array([10.0, 1, 2, 3, 4, 5, 6, 7, 8, -50])  # n = 10: 2 cut from each end
    assert stats.iqm([x]) == pytest.approx(np.mean([2, 3, 4, 5, 6, 7]))
    assert stats.iqm([np.arange(8.0)]) == pytest.approx(np.mean([2, 3, 4, 5]))  # 8 // 4 = 2 cut
    assert stats.iqm([np.array([3.0, 1.0, 2.0])]) == pytest.approx(2.0)  # n = 3: nothing cut
    # tasks are pooled: the IQM of all runs of all tasks
    assert stats.iqm([np.arange(4.0), np.arange(4.0, 8.0)]) == stats.iqm([np.arange(8.0)])
    with pytest.raises(ValueError, match="at least one run"):
        stats.iqm([np.array([])])


def test_probability_of_improvement_counts_ties_half():
    assert stats.probability_of_improvement([np.array([2.0, 3.0])], [np.array([1.0, 1.0])]) == 1.0
    assert stats.probability_of_improvement([np.zeros(4)], [np.zeros(3)]) == 0.5
    # pairs (x, y): (1,0) win, (1,2) loss, (2,0) win, (2,2) tie -> (2 + 0.5) / 4
    assert stats.probability_of_improvement([np.array([1.0, 2.0])], [np.array([0.0, 2.0])]) == 0.625
    # averaged over tasks
    p = stats.probability_of_improvement([np.array([1.0]), np.array([0.0])], [np.array([0.0]), np.array([1.0])])
    assert p == 0.5
    with pytest.raises(ValueError, match="tasks"):
        stats.probability_of_improvement([np.ones(2)], [np.ones(2), np.ones(2)])


def test_bootstrap_iqm_interval():
    rng = np.random.default_rng(0)
    x = rng.normal(5.0, 1.0, size=10)
    est, lo, hi = stats.stratified_bootstrap("iqm", [x], n_boot=2000)
    assert est == stats.iqm([x]) and lo < est < hi and 3.5 < lo and hi < 6.5
    assert stats.stratified_bootstrap("iqm", [x], n_boot=2000) == (est, lo, hi)  # seeded
    assert stats.stratified_bootstrap("iqm", [x], n_boot=2000, seed=1) != (est, lo, hi)
    assert stats.stratified_bootstrap("iqm", [np.full(10, 2.5)]) == (2.5, 2.5, 2.5)


def test_bootstrap_is_stratified_by_task():
    """Resampling within tasks: every resample keeps 10 runs of each task, so a pooled IQM of two tasks whose
    scores never overlap (0-9 and 100-109) stays between them, and its interval is narrower than if runs
    were drawn from the pool (which would sometimes draw 20 runs of one task)."""
    a, b = np.arange(10.0), np.arange(100.0, 110.0)
    est, lo, hi = stats.stratified_bootstrap("iqm", [a, b], n_boot=4000)
    assert est == stats.iqm([np.concatenate([a, b])])
    assert 5 < lo < est < hi < 104
    pooled = np.concatenate([a, b])
    rng = np.random.default_rng(0)
    unstratified = [stats.iqm([pooled[rng.integers(0, 20, 20)]]) for _ in range(4000)]
    assert hi - lo < np.subtract(*np.quantile(unstratified, [0.975, 0.025]))


def test_bootstrap_probability_of_improvement():
    better, worse = np.arange(10.0) + 20, np.arange(10.0)
    assert stats.stratified_bootstrap("probability_of_improvement", [better], [worse]) == (1.0, 1.0, 1.0)
    rng = np.random.default_rng(3)
    x, y = rng.normal(1.0, 1.0, 10), rng.normal(0.0, 1.0, 10)
    est, lo, hi = stats.stratified_bootstrap("probability_of_improvement", [x], [y], n_boot=2000)
    assert est == stats.probability_of_improvement([x], [y]) and 0 <= lo < est < hi <= 1
    # the estimate of Y over X is the complement
    rev = stats.stratified_bootstrap("probability_of_improvement", [y], [x], n_boot=2000)
    assert rev[0] == pytest.approx(1 - est)


def test_bad_arguments():
    with pytest.raises(ValueError, match="n_boot"):
        stats.stratified_bootstrap("iqm", [np.ones(3)], n_boot=0)
    with pytest.raises(ValueError, match="alpha"):
        stats.stratified_bootstrap("iqm", [np.ones(3)], alpha=1.0)
    with pytest.raises(ValueError, match="unknown statistic 'median'"):
        stats.stratified_bootstrap("median", [np.ones(3)])


# --- the verdict rules (DECISIONS.md §7)
def test_interval_rules():
    assert stats.interval_verdict("greater", 0.1, 0.5, 0.0) == stats.HOLDS
    assert stats.interval_verdict("greater", -0.5, -0.1, 0.0) == stats.FAILS
    assert stats.interval_verdict("greater", -0.1, 0.1, 0.0) == stats.INCONCLUSIVE
    assert stats.interval_verdict("less", -0.5, -0.1, 0.0) == stats.HOLDS
    # "about 22 m/s": the interval inside 21.5-22.5 holds, disjoint fails, overlapping is inconclusive
    assert stats.interval_verdict("about", 21.6, 22.4, 22.0, 0.5) == stats.HOLDS
    assert stats.interval_verdict("about", 22.6, 23.0, 22.0, 0.5) == stats.FAILS
    assert stats.interval_verdict("about", 22.2, 22.8, 22.0, 0.5) == stats.INCONCLUSIVE
    assert stats.combine([stats.HOLDS, stats.HOLDS]) == stats.HOLDS
    assert stats.combine([stats.HOLDS, stats.INCONCLUSIVE]) == stats.INCONCLUSIVE
    assert stats.combine([stats.INCONCLUSIVE, stats.FAILS, stats.NOT_RUN]) == stats.FAILS


def test_rate_rules_against_no_collisions_at_the_printed_precision():
    # 0 of 1500: the exact upper bound 1 - 0.025^(1/1500) = 0.0025 < 0.005, "no collisions" holds
    assert stats.rate_verdict("no_collisions", 0, 1500)[0] == stats.HOLDS
    assert stats.rate_verdict("collides", 0, 1500)[0] == stats.FAILS
    # 0 of 300: the bound 0.0122 reaches past 0.005, undecided either way
    assert stats.rate_verdict("no_collisions", 0, 300)[0] == stats.INCONCLUSIVE
    assert stats.rate_verdict("collides", 0, 300)[0] == stats.INCONCLUSIVE
    # 30 of 1500: the lower bound 0.0135 > 0.005
    verdict, lo, hi = stats.rate_verdict("collides", 30, 1500)
    assert verdict == stats.HOLDS and (lo, hi) == stats.clopper_pearson(30, 1500)


def test_consistency_interval_widens_about_our_mean_and_adds_the_printed_digit():
    lo, hi = stats.consistency_interval(0.10, 0.06, 0.12, float("nan"), 0.005)
    assert lo == pytest.approx(0.10 - 2 ** 0.5 * 0.04 - 0.005) and hi == pytest.approx(0.10 + 2 ** 0.5 * 0.02 + 0.005)
    assert stats.consistency_interval(0.0, 0.0, 0.0, 0.01, 0.005) == pytest.approx((-0.005, 2 ** 0.5 * 0.01 + 0.005))


def test_welch_contrast_matches_the_textbook_difference():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0, 6.0, 8.0])
    est, lo, hi = stats.welch_contrast_ci([a, b], [1, -1])
    # Welch by hand: se^2 = 1/3 + (20/3)/4 = 2, df = 4 / ((1/3)^2 / 2 + (5/3)^2 / 3) = 4.075, t_0.975(4.075) = 2.756
    # (between the tables' 2.776 at 4 and 2.571 at 5 degrees of freedom)
    assert est == -3.0 and hi - est == pytest.approx(2.756 * 2 ** 0.5, rel=2e-3) and est - lo == pytest.approx(hi - est)
