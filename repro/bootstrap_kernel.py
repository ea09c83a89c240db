"""The inner loop of the high-power two-level bootstrap (``repro.stats.hierarchical_bootstrap_means``),
compiled: the sums of a seed's episodes resampled with replacement, 10,000 times over up to 500 episodes per
seed and 10 seeds per method, about 10^9 draws for the claims ledger.

The draws come from an explicit SplitMix64 stream (its state passed in and nothing global): each output's two
32-bit halves are two draws, each mapped to an episode index by a multiply-shift (bias below n / 2^32, 10^-7 for
500 episodes); the mixing, not the sum, is the loop's cost, so two draws per output make it about 1.5 times
faster."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_LOW32 = np.uint64(0xFFFFFFFF)


@njit(cache=True, parallel=True)
def resample_sums(values, count, state):
    """``count`` sums of ``len(values)`` episodes drawn with replacement from ``values``; ``state`` (uint64)
    seeds the stream.  Each SplitMix64 output gives two draws (its high and low 32 bits); the stream is a
    counter, so sum ``b`` starts at output ``b * ceil(n / 2)`` of the one stream: the sums are computed in
    parallel and equal one thread's bit for bit, whatever the number of threads."""
    n = values.size
    nn = np.uint64(n)
    outputs = np.uint64((n + 1) // 2)  # SplitMix64 outputs per sum
    out = np.empty(count)
    for b in prange(count):
        s = np.uint64(state) + np.uint64(b) * outputs * _GOLDEN
        acc = 0.0
        for i in range(0, n, 2):
            s += _GOLDEN
            z = s
            z = (z ^ (z >> np.uint64(30))) * _MIX1
            z = (z ^ (z >> np.uint64(27))) * _MIX2
            z = z ^ (z >> np.uint64(31))
            acc += values[((z >> np.uint64(32)) * nn) >> np.uint64(32)]
            if i + 1 < n:
                acc += values[((z & _LOW32) * nn) >> np.uint64(32)]
        out[b] = acc
    return out
