"""The inner loop of the high-power two-level bootstrap (``repro.experiments.stats.hierarchical_bootstrap_means``),
compiled: the sums of a seed's episodes resampled with replacement, 10,000 times over up to 500 episodes per
seed and 10 seeds per method, about 10^9 draws for the claims ledger.

The draws come from an explicit SplitMix64 stream (its state passed in and nothing global), each mapped to an
episode index by a multiply-shift (bias below n / 2^32, 10^-7 for 500 episodes)."""

from __future__ import annotations

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


@njit(cache=True)
def resample_sums(values, count, state):
    """``count`` sums of ``len(values)`` episodes drawn with replacement from ``values``; ``state`` (uint64)
    seeds the stream."""
    n = values.size
    out = np.empty(count)
    s = np.uint64(state)
    for b in range(count):
        acc = 0.0
        for _ in range(n):
            s += _GOLDEN
            z = s
            z = (z ^ (z >> np.uint64(30))) * _MIX1
            z = (z ^ (z >> np.uint64(27))) * _MIX2
            z = z ^ (z >> np.uint64(31))
            acc += values[((z >> np.uint64(32)) * np.uint64(n)) >> np.uint64(32)]
        out[b] = acc
    return out
