"""Small pure statistics used by figures, tables and the scorecard (numpy only)."""

from __future__ import annotations

import numpy as np


def trailing_mean(x, window: int = 10) -> np.ndarray:
    """Mean over the current and up to ``window - 1`` previous points (the authors' ``smooth(x, 9)``)."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return x
    c = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(1, x.size + 1)
    lo = np.maximum(i - window, 0)
    return (c[i] - c[lo]) / (i - lo)


def mean_std_over_seeds(curves) -> tuple[np.ndarray, np.ndarray]:
    """Mean and population std (``np.std``, ddof 0) across seeds, truncated to the shortest curve."""
    curves = [np.asarray(c, dtype=float) for c in curves]
    if not curves:
        return np.array([]), np.array([])
    n = min(c.size for c in curves)
    stack = np.stack([c[:n] for c in curves])
    return stack.mean(axis=0), stack.std(axis=0)


def smoothed_band(curves, window: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """The paper's curve: smooth each seed, then mean +- std over seeds."""
    return mean_std_over_seeds([trailing_mean(c, window) for c in curves])


def epoch_means(episode, values, epoch: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Mean of ``values`` per block of ``epoch`` consecutive training episodes.

    Returns (epoch index starting at 1, mean); a trailing incomplete block is dropped so a running run
    does not show a noisy last point.
    """
    episode = np.asarray(episode, dtype=int)
    values = np.asarray(values, dtype=float)
    n_full = (int(episode.max()) + 1) // epoch if episode.size else 0
    idx = episode // epoch
    keep = idx < n_full
    sums = np.bincount(idx[keep], weights=values[keep], minlength=n_full)
    counts = np.bincount(idx[keep], minlength=n_full)
    with np.errstate(invalid="ignore"):
        means = sums / counts
    return np.arange(1, n_full + 1), means


def stratified_bootstrap_ci(groups, n_boot: int = 10_000, seed: int = 0, alpha: float = 0.05):
    """(mean, lo, hi): percentile bootstrap of the pooled mean, resampling episodes within each seed.

    ``groups`` = one array of per-episode values per seed. Resampling within seeds keeps every seed's
    weight fixed, as rliable's stratified bootstrap does for runs x tasks.
    """
    groups = [np.asarray(g, dtype=float) for g in groups if len(g)]
    if not groups:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    total = sum(g.size for g in groups)
    boot = np.zeros(n_boot)
    for g in groups:
        boot += g[rng.integers(0, g.size, size=(n_boot, g.size))].sum(axis=1)
    boot /= total
    mean = float(np.concatenate(groups).mean())
    lo, hi = np.quantile(boot, [alpha / 2, 1 - alpha / 2])
    return mean, float(lo), float(hi)


def outside(ours: float, paper: float, tol: float) -> bool:
    """True when our mean differs from the paper's number by more than the paper's own noise ``tol``."""
    return bool(abs(ours - paper) > tol + 1e-12)
