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
    groups = _seed_groups(groups)
    if not groups:
        return float("nan"), float("nan"), float("nan")
    boot = _hierarchical_means(groups, np.random.default_rng(seed), n_boot)
    lo, hi = np.quantile(boot, [alpha / 2, 1 - alpha / 2])
    return float(np.concatenate(groups).mean()), float(lo), float(hi)


def hierarchical_bootstrap_means(groups, n_boot: int = 10_000, seed: int = 0) -> np.ndarray:
    """``n_boot`` pooled means of two-level resamples (DECISIONS.md §2: the seeds with replacement, then within
    every drawn seed as many of its episodes as it has, with replacement), one method's bootstrap distribution.

    Drawn per seed rather than per resample, so large sets (10 seeds x 500 episodes) stay fast: a 0/1 seed (a
    collision column) draws the sum of its resampled episodes from the binomial it exactly follows, any other
    seed's resampled sums come from a compiled loop (:mod:`repro.experiments.bootstrap_kernel`)."""
    groups = _seed_groups(groups)
    if not groups:
        return np.full(n_boot, np.nan)
    rng = np.random.default_rng(seed)
    k = len(groups)
    sizes = np.array([g.size for g in groups])
    drawn = rng.integers(0, k, size=(n_boot, k))  # level 1: seeds
    sums = np.zeros((n_boot, k))
    for j, g in enumerate(groups):
        at = drawn == j
        c = int(at.sum())
        if not c:
            continue
        if np.isin(g, (0.0, 1.0)).all():
            sums[at] = rng.binomial(g.size, g.mean(), size=c)
        else:  # level 2, compiled (its own explicit stream, seeded from this generator)
            from repro.experiments.bootstrap_kernel import resample_sums

            sums[at] = resample_sums(g, c, np.uint64(rng.integers(0, 2 ** 63)))
    return sums.sum(axis=1) / sizes[drawn].sum(axis=1)


def percentile_interval(boot, alpha: float = 0.05) -> tuple[float, float]:
    lo, hi = np.quantile(np.asarray(boot, dtype=float), [alpha / 2, 1 - alpha / 2])
    return float(lo), float(hi)


def _seed_groups(groups) -> list[np.ndarray]:
    return [np.asarray(g, dtype=float).reshape(-1) for g in groups if len(g)]


def _hierarchical_means(groups: list[np.ndarray], rng: np.random.Generator, n_boot: int) -> np.ndarray:
    """``n_boot`` pooled means of two-level resamples (seeds, then episodes within each drawn seed)."""
    k = len(groups)
    sizes = np.array([g.size for g in groups])
    width = int(sizes.max())
    values = np.zeros((k, width))
    for i, g in enumerate(groups):
        values[i, :g.size] = g
    drawn = rng.integers(0, k, size=(n_boot, k))  # level 1: seeds
    n = sizes[drawn]  # (n_boot, k) episodes of each drawn seed
    # level 2: episodes, uniform over each drawn seed's own episodes; columns past its size are padding (one flat
    # gather: the same draws and sums as values[drawn[..., None], idx], without the 3-d fancy index)
    idx = np.floor(rng.random((n_boot, k, width)) * n[..., None]).astype(np.int64)
    picked = values.reshape(-1)[drawn[..., None] * width + idx]
    if (sizes < width).any():
        picked[np.arange(width)[None, None, :] >= n[..., None]] = 0.0
    return picked.sum(axis=(1, 2)) / n.sum(axis=1)


def welch_contrast_ci(samples, weights, alpha: float = 0.05) -> tuple[float, float, float]:
    """(estimate, lo, hi) of sum_i w_i mean(samples_i) with Welch's t-interval (Welch-Satterthwaite degrees of
    freedom): per-seed values of independent groups.  ``[a, b], [1, -1]`` is Welch's difference of two means,
    ``[a], [1]`` the one-sample t-interval.  A group of one value gives NaN bounds (no spread to estimate);
    groups without spread give the point."""
    from scipy.special import stdtrit  # the t quantile (scipy.stats.t.ppf without its per-call overhead)

    xs = [np.asarray(x, dtype=float).reshape(-1) for x in samples]
    w = np.asarray(weights, dtype=float)
    if len(xs) != w.size or any(x.size == 0 for x in xs):
        raise ValueError("one non-empty sample per weight")
    est = float(sum(wi * x.mean() for wi, x in zip(w, xs, strict=True)))
    if any(x.size < 2 for x in xs):
        return est, float("nan"), float("nan")
    terms = np.array([wi ** 2 * x.var(ddof=1) / x.size for wi, x in zip(w, xs, strict=True)])
    var = float(terms.sum())
    if var == 0.0:
        return est, est, est
    df = var ** 2 / float(sum(t ** 2 / (x.size - 1) for t, x in zip(terms, xs, strict=True)))
    half = float(stdtrit(df, 1 - alpha / 2)) * var ** 0.5
    return est, est - half, est + half


def clopper_pearson(events: int, n: int, alpha: float = 0.05) -> tuple[float, float]:
    """Exact (Clopper-Pearson) two-sided 1 - alpha interval of a rate with ``events`` in ``n`` trials."""
    from scipy import stats as st

    if n < 1 or not 0 <= events <= n:
        raise ValueError(f"need 0 <= events <= n and n >= 1, got {events} of {n}")
    lo = 0.0 if events == 0 else float(st.beta.ppf(alpha / 2, events, n - events + 1))
    hi = 1.0 if events == n else float(st.beta.ppf(1 - alpha / 2, events + 1, n - events))
    return lo, hi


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
