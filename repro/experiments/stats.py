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
    weight fixed, as rliable's stratified bootstrap does for runs x tasks. It ignores seed-to-seed variance:
    the tables use :func:`hierarchical_bootstrap_ci` (DECISIONS.md §2).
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


def hierarchical_bootstrap_ci(groups, n_boot: int = 10_000, seed: int = 0, alpha: float = 0.05):
    """(mean, lo, hi): two-level percentile bootstrap of the pooled mean (DECISIONS.md §2).

    Each resample draws as many seeds as there are, with replacement, then within every drawn seed as many
    of its episodes as it has, with replacement; the statistic is the mean of all drawn episodes. So the
    interval holds both the seed-to-seed spread and the episode noise (one seed: the within-seed bootstrap).
    ``groups`` = one array of per-episode values per seed; a fixed ``numpy`` generator makes it repeatable.
    """
    groups = [np.asarray(g, dtype=float).reshape(-1) for g in groups if len(g)]
    if not groups:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    k = len(groups)
    sizes = np.array([g.size for g in groups])
    width = int(sizes.max())
    values = np.zeros((k, width))
    for i, g in enumerate(groups):
        values[i, :g.size] = g
    drawn = rng.integers(0, k, size=(n_boot, k))  # level 1: seeds
    n = sizes[drawn]  # (n_boot, k) episodes of each drawn seed
    # level 2: episodes, uniform over each drawn seed's own episodes; columns past its size are padding
    idx = np.floor(rng.random((n_boot, k, width)) * n[..., None]).astype(np.int64)
    picked = values[drawn[..., None], idx]
    picked[np.arange(width)[None, None, :] >= n[..., None]] = 0.0
    boot = picked.sum(axis=(1, 2)) / n.sum(axis=1)
    mean = float(np.concatenate(groups).mean())
    lo, hi = np.quantile(boot, [alpha / 2, 1 - alpha / 2])
    return mean, float(lo), float(hi)


def zero_event_upper_bound(n: int, alpha: float = 0.05) -> float:
    """Exact one-sided (1 - alpha) upper bound of a rate with 0 events in ``n`` trials: 1 - alpha^(1/n)
    (the Clopper-Pearson bound; about 3 / n, the "rule of three")."""
    if n < 1:
        return float("nan")
    return float(1.0 - alpha ** (1.0 / n))


def distinct_outcomes(keys) -> list[int]:
    """Indices of the first occurrence of each distinct outcome among ``keys`` (one hashable per seed, e.g.
    the bytes of its test episodes): seeds that played identical episodes are one sample, not several."""
    first: dict = {}
    for i, key in enumerate(keys):
        first.setdefault(key, i)
    return sorted(first.values())


def outside(ours: float, paper: float, tol: float) -> bool:
    """True when our mean differs from the paper's number by more than the paper's own noise ``tol``."""
    return bool(abs(ours - paper) > tol + 1e-12)
