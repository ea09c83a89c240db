"""Interval estimates for the test tables: pure functions of the per-episode values, fixed seeds.

In the spirit of rliable: a percentile bootstrap of the mean, resampling episodes with replacement
from a ``numpy.random.Generator`` seeded explicitly, so the same values always give the same interval.
"""

from __future__ import annotations

import numpy as np


def bootstrap_ci(values, n_boot: int = 10000, seed: int = 0, alpha: float = 0.05) -> tuple[float, float]:
    """Percentile bootstrap ``(low, high)`` of the mean of ``values`` at level ``1 - alpha``.

    Empty ``values`` give ``(nan, nan)``; a constant sample gives the degenerate interval at that value.
    """
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    if x.size == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(n_boot, x.size))].mean(axis=1)
    low, high = np.quantile(means, [alpha / 2.0, 1.0 - alpha / 2.0])
    return float(low), float(high)


def mean_ci(values, n_boot: int = 10000, seed: int = 0, alpha: float = 0.05) -> dict:
    """``{"mean", "ci_low", "ci_high"}`` of ``values`` (the shape test.json uses)."""
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    low, high = bootstrap_ci(x, n_boot=n_boot, seed=seed, alpha=alpha)
    return {"mean": float(x.mean()) if x.size else float("nan"), "ci_low": low, "ci_high": high}
