"""Helpers the algorithm tests share: nested checkpoint equality and a hand-built episode buffer."""

import numpy as np
import torch

from repro.algos.evaluate import EpisodeBuffer


def same(a, b) -> bool:
    """Nested checkpoint entries equal (tensors bit for bit)."""
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and torch.equal(a, b)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def hand_buffer(n_cav=2, steps=4, seed=0) -> EpisodeBuffer:
    """Random observations and actions, a global reward (one value per step) for ``n_cav`` agents."""
    rng = np.random.default_rng(seed)
    buf = EpisodeBuffer(3)
    buf.obs[:steps, :n_cav] = rng.normal(size=(steps, n_cav, 5, 5))
    buf.actions[:steps, :n_cav] = rng.integers(0, 5, size=(steps, n_cav))
    buf.rewards[:steps, :n_cav] = rng.normal(size=(steps, 1)) * 20
    buf.steps, buf.n_cav = steps, n_cav
    return buf
