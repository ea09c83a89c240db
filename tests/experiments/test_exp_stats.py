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
