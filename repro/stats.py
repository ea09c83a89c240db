"""The suite's statistics, each rule once, as small pure functions of arrays (DECISIONS.md §2 and §7).

- curves: the paper's smoothing and per-epoch means;
- intervals: the one-level bootstrap of a run's test summary (test.json), the two-level (hierarchical) bootstrap
  of a method's pooled mean over seeds x episodes, Welch's t-interval of per-seed values, the exact
  (Clopper-Pearson) bounds of a rate;
- run aggregates in the style of rliable (Agarwal et al., NeurIPS 2021): IQM, probability of improvement, the
  stratified bootstrap of either;
- the verdict rules of §7: a claim's interval against its target, a rate against "no collisions", several cases
  combined, and a table cell's consistency interval.

numpy only at import; the t and beta quantiles come from ``scipy.special`` when asked for, the two-level
bootstrap's inner loop from a compiled kernel (:mod:`repro.bootstrap_kernel`).  Every random draw comes from a
generator seeded by the caller: the same values and seed always give the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

N_BOOT = 10_000  # bootstrap resamples (DECISIONS.md §2)
ALPHA = 0.05  # 95 % intervals


# --- curves ---------------------------------------------------------------------------------------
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


def distinct_outcomes(keys) -> list[int]:
    """Indices of the first occurrence of each distinct outcome among ``keys`` (one hashable per seed, e.g.
    the bytes of its test episodes): seeds that played identical episodes are one sample, not several."""
    first: dict = {}
    for i, key in enumerate(keys):
        first.setdefault(key, i)
    return sorted(first.values())


# --- intervals ------------------------------------------------------------------------------------
def _check_level(n_boot: int, alpha: float) -> None:
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")


def percentile_interval(boot, alpha: float = ALPHA) -> tuple[float, float]:
    """The percentile interval of a bootstrap distribution at level 1 - alpha."""
    lo, hi = np.quantile(np.asarray(boot, dtype=float), [alpha / 2, 1 - alpha / 2])
    return float(lo), float(hi)


def bootstrap_ci(values, n_boot: int = N_BOOT, seed: int = 0, alpha: float = ALPHA) -> tuple[float, float]:
    """Percentile bootstrap ``(low, high)`` of the mean of ``values``, episodes resampled with replacement (one
    level: a run's own test episodes, its test.json).  Empty ``values`` give ``(nan, nan)``; a constant sample
    gives the degenerate interval at that value."""
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    _check_level(n_boot, alpha)
    if x.size == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    return percentile_interval(x[rng.integers(0, x.size, size=(n_boot, x.size))].mean(axis=1), alpha)


def mean_ci(values, n_boot: int = N_BOOT, seed: int = 0, alpha: float = ALPHA) -> dict:
    """``{"mean", "ci_low", "ci_high"}`` of ``values`` (the shape test.json uses)."""
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    low, high = bootstrap_ci(x, n_boot=n_boot, seed=seed, alpha=alpha)
    return {"mean": float(x.mean()) if x.size else float("nan"), "ci_low": low, "ci_high": high}


def pooled_mean(groups) -> float:
    """The mean of every episode of every seed pooled (NaN for none)."""
    groups = _seed_groups(groups)
    return float(np.concatenate(groups).mean()) if groups else float("nan")


def hierarchical_bootstrap_means(groups, n_boot: int = N_BOOT, seed: int = 0) -> np.ndarray:
    """``n_boot`` pooled means of two-level resamples, one method's bootstrap distribution (DECISIONS.md §2).

    Each resample draws as many seeds as there are, with replacement, then within every drawn seed as many of
    its episodes as it has, with replacement; the statistic is the mean of all drawn episodes.  So the interval
    holds both the seed-to-seed spread and the episode noise (one seed: the within-seed bootstrap).  ``groups`` =
    one array of per-episode values per seed.

    Drawn per seed rather than per resample, so large sets (10 seeds x 500 episodes) stay fast: a 0/1 seed (a
    collision column) draws the sum of its resampled episodes from the binomial it exactly follows, any other
    seed's resampled sums come from a compiled loop (:mod:`repro.bootstrap_kernel`)."""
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
            from repro.bootstrap_kernel import resample_sums

            sums[at] = resample_sums(g, c, np.uint64(rng.integers(0, 2 ** 63)))
    return sums.sum(axis=1) / sizes[drawn].sum(axis=1)


def _seed_groups(groups) -> list[np.ndarray]:
    return [np.asarray(g, dtype=float).reshape(-1) for g in groups if len(g)]


def welch_contrast_ci(samples, weights, alpha: float = ALPHA) -> tuple[float, float, float]:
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


def clopper_pearson(events: int, n: int, alpha: float = ALPHA) -> tuple[float, float]:
    """Exact (Clopper-Pearson) two-sided 1 - alpha interval of a rate with ``events`` in ``n`` trials."""
    from scipy.special import betaincinv  # the beta quantile: scipy.stats.beta.ppf's values, without its import

    if n < 1 or not 0 <= events <= n:
        raise ValueError(f"need 0 <= events <= n and n >= 1, got {events} of {n}")
    lo = 0.0 if events == 0 else float(betaincinv(events, n - events + 1, alpha / 2))
    hi = 1.0 if events == n else float(betaincinv(events + 1, n - events, 1 - alpha / 2))
    return lo, hi


def zero_event_upper_bound(n: int, alpha: float = ALPHA) -> float:
    """Exact one-sided (1 - alpha) upper bound of a rate with 0 events in ``n`` trials: 1 - alpha^(1/n)
    (the Clopper-Pearson bound; about 3 / n, the "rule of three")."""
    if n < 1:
        return float("nan")
    return float(1.0 - alpha ** (1.0 / n))


# --- run aggregates (rliable) -------------------------------------------------------------------------
# Scores are one number per run (e.g. a run's mean test return), grouped by task (a traffic density):
# ``scores`` = one 1-D array of run scores per task (``[x]`` for one task).
def _tasks(scores) -> list[np.ndarray]:
    out = [np.asarray(s, dtype=np.float64).reshape(-1) for s in scores]
    if not out or any(s.size == 0 for s in out):
        raise ValueError("every task needs at least one run score")
    return out


def iqm(scores) -> float:
    """Interquartile mean of the run scores of every task pooled: the mean of the middle 50 % after cutting
    ``floor(n / 4)`` scores from each end (``scipy.stats.trim_mean(x, 0.25)``, rliable's IQM)."""
    return float(_iqm_rows(np.concatenate(_tasks(scores))))


def _iqm_rows(x: np.ndarray) -> np.ndarray:
    """IQM along the last axis (rows of resampled scores)."""
    n = x.shape[-1]
    cut = int(0.25 * n)
    return np.sort(x, axis=-1)[..., cut:n - cut].mean(axis=-1)


def probability_of_improvement(x_scores, y_scores) -> float:
    """P(X > Y): over tasks, the mean of P(a run of X beats a run of Y on the task), ties counting 1/2 (the
    Mann-Whitney U statistic over n m)."""
    xs, ys = _tasks(x_scores), _tasks(y_scores)
    if len(xs) != len(ys):
        raise ValueError(f"X has {len(xs)} tasks, Y {len(ys)}")
    return float(np.mean([_wins(x[None], y[None])[0] for x, y in zip(xs, ys, strict=True)]))


def _wins(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per row b: mean over pairs (i, j) of [x_bi > y_bj] + [x_bi == y_bj] / 2."""
    d = x[:, :, None] - y[:, None, :]
    return ((d > 0).mean(axis=(1, 2)) + 0.5 * (d == 0).mean(axis=(1, 2)))


def _resample(rng: np.random.Generator, scores: list[np.ndarray], n_boot: int) -> list[np.ndarray]:
    """Per task, ``n_boot`` resamples (rows) of its runs with replacement."""
    return [s[rng.integers(0, s.size, size=(n_boot, s.size))] for s in scores]


def stratified_bootstrap(statistic: str, *scores, n_boot: int = N_BOOT, seed: int = 0,
                         alpha: float = ALPHA) -> tuple[float, float, float]:
    """(estimate, ci_low, ci_high) of ``statistic`` ("iqm" of one algorithm's ``scores``, or
    "probability_of_improvement" of X's scores over Y's) with a percentile stratified bootstrap CI at level
    1 - alpha: the runs of each task (and of each algorithm) are resampled with replacement."""
    if statistic not in AGGREGATES:
        raise ValueError(f"unknown statistic {statistic!r}; choose one of {', '.join(AGGREGATES)}")
    _check_level(n_boot, alpha)
    rng = np.random.default_rng(seed)
    tasks = [_tasks(s) for s in scores]
    point, boot = AGGREGATES[statistic](rng, tasks, n_boot)
    return (point, *percentile_interval(boot, alpha))


def _boot_iqm(rng, tasks, n_boot):
    (scores,) = tasks
    return iqm(scores), _iqm_rows(np.concatenate(_resample(rng, scores, n_boot), axis=1))


def _boot_poi(rng, tasks, n_boot):
    xs, ys = tasks
    point = probability_of_improvement(xs, ys)
    rx, ry = _resample(rng, xs, n_boot), _resample(rng, ys, n_boot)
    return point, np.mean([_wins(a, b) for a, b in zip(rx, ry, strict=True)], axis=0)


AGGREGATES: dict[str, Callable] = {"iqm": _boot_iqm, "probability_of_improvement": _boot_poi}


# --- verdicts (DECISIONS.md §7) ------------------------------------------------------------------------
HOLDS, FAILS, INCONCLUSIVE, NOT_TESTABLE, NOT_RUN = "holds", "fails", "inconclusive", "not testable", "not run yet"
NO_COLLISION_PRECISION = 0.005  # "no collisions" = collision rate 0.00 at the paper's printed precision
WIDEN = math.sqrt(2.0)  # a cell's CI widened for the paper's own sampling noise


def interval_verdict(test: str, lo: float, hi: float, value: float, tol: float = 0.0) -> str:
    """A claim's 95 % interval [lo, hi] against its target: ``greater`` / ``less`` than ``value``, or ``about``
    value +- tol.  Holds when the whole interval is on the claimed side, fails when it is all on the other."""
    if math.isnan(lo) or math.isnan(hi):
        return INCONCLUSIVE
    if test == "greater":
        return HOLDS if lo > value else FAILS if hi < value else INCONCLUSIVE
    if test == "less":
        return HOLDS if hi < value else FAILS if lo > value else INCONCLUSIVE
    if test == "about":
        return HOLDS if value - tol <= lo and hi <= value + tol else \
            FAILS if hi < value - tol or lo > value + tol else INCONCLUSIVE
    raise ValueError(f"unknown interval test {test!r}")


def rate_verdict(test: str, events: int, n: int) -> tuple[str, float, float]:
    """(verdict, lo, hi) of ``no_collisions`` / ``collides`` from the exact Clopper-Pearson 95 % bounds against
    :data:`NO_COLLISION_PRECISION`."""
    lo, hi = clopper_pearson(events, n)
    free = HOLDS if hi < NO_COLLISION_PRECISION else FAILS if lo > NO_COLLISION_PRECISION else INCONCLUSIVE
    if test == "no_collisions":
        return free, lo, hi
    return {HOLDS: FAILS, FAILS: HOLDS}.get(free, INCONCLUSIVE), lo, hi


def combine(verdicts) -> str:
    """A claim over several cases: holds when every case holds, fails when any fails, else inconclusive (parts not
    run yet make the whole not run yet unless another part already fails)."""
    verdicts = list(verdicts)
    if FAILS in verdicts:
        return FAILS
    if NOT_RUN in verdicts:
        return NOT_RUN
    return HOLDS if verdicts and all(v == HOLDS for v in verdicts) else INCONCLUSIVE


def consistency_interval(mean: float, lo: float, hi: float, upper_0_events: float,
                         rounding: float) -> tuple[float, float]:
    """A table cell's interval for the paper's value: our 95 % CI widened by sqrt(2) about our mean, plus
    ``rounding`` (half the paper's last printed digit); a cell without collisions: [0, sqrt(2) u] with u its exact
    upper bound."""
    if not math.isnan(upper_0_events):
        return 0.0 - rounding, WIDEN * upper_0_events + rounding
    return mean - WIDEN * (mean - lo) - rounding, mean + WIDEN * (hi - mean) + rounding
