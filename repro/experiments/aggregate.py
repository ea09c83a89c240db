"""Aggregate statistics over runs in the style of rliable (Agarwal et al., NeurIPS 2021), numpy only.

Scores are one number per run (e.g. a run's collision rate over its 30 test episodes), grouped by task (here
a traffic density): ``scores`` = a list with one 1-D array of run scores per task (``[x]`` for one task).

- :func:`iqm`: the interquartile mean over every run of every task, the mean of the middle 50 % after
  cutting ``floor(n / 4)`` scores from each end (``scipy.stats.trim_mean(x, 0.25)``, rliable's IQM);
- :func:`probability_of_improvement`: P(X > Y), the probability that a run of X scores better than a run of
  Y on a task, ties counting one half (the Mann-Whitney U statistic over n m), averaged over tasks;
- :func:`stratified_bootstrap`: percentile CI of such a statistic, resampling runs with replacement within
  each task (each algorithm's runs independently), from a generator seeded explicitly.

Every function is pure: the same scores and seed always give the same interval.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

N_BOOT = 10_000  # resamples (DECISIONS.md §2)
ALPHA = 0.05  # 95 % intervals


def _tasks(scores) -> list[np.ndarray]:
    out = [np.asarray(s, dtype=np.float64).reshape(-1) for s in scores]
    if not out or any(s.size == 0 for s in out):
        raise ValueError("every task needs at least one run score")
    return out


def iqm(scores) -> float:
    """Interquartile mean of the run scores of every task pooled."""
    return float(_iqm_rows(np.concatenate(_tasks(scores))))


def _iqm_rows(x: np.ndarray) -> np.ndarray:
    """IQM along the last axis (rows of resampled scores)."""
    n = x.shape[-1]
    cut = int(0.25 * n)
    return np.sort(x, axis=-1)[..., cut:n - cut].mean(axis=-1)


def probability_of_improvement(x_scores, y_scores) -> float:
    """P(X > Y): over tasks, the mean of P(a run of X beats a run of Y on the task), ties counting 1/2."""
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
    if statistic not in STATISTICS:
        raise ValueError(f"unknown statistic {statistic!r}; choose one of {', '.join(STATISTICS)}")
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    rng = np.random.default_rng(seed)
    tasks = [_tasks(s) for s in scores]
    point, boot = STATISTICS[statistic](rng, tasks, n_boot)
    lo, hi = np.quantile(boot, [alpha / 2, 1 - alpha / 2])
    return point, float(lo), float(hi)


def _boot_iqm(rng, tasks, n_boot):
    (scores,) = tasks
    return iqm(scores), _iqm_rows(np.concatenate(_resample(rng, scores, n_boot), axis=1))


def _boot_poi(rng, tasks, n_boot):
    xs, ys = tasks
    point = probability_of_improvement(xs, ys)
    rx, ry = _resample(rng, xs, n_boot), _resample(rng, ys, n_boot)
    return point, np.mean([_wins(a, b) for a, b in zip(rx, ry, strict=True)], axis=0)


STATISTICS: dict[str, Callable] = {"iqm": _boot_iqm, "probability_of_improvement": _boot_poi}
