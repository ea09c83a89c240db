"""Helpers the algorithm tests share: nested checkpoint equality, a hand-built episode buffer, and the cases
of the tests parametrised over the ALGORITHMS table."""

import math

import numpy as np
import torch

from repro.algorithms import ALGORITHMS, TRAINED_HERE
from repro.algos.config import CONFIGS, VARIANTS
from repro.algos.evaluate import EpisodeBuffer


def same(a, b) -> bool:
    """Nested checkpoint entries equal (tensors bit for bit; NaN equals NaN: a loss no batch completed)."""
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and torch.equal(a, b)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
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


# --- one case per entry of the ALGORITHMS table our trainer trains, and per variant (another library's: tests/interop)
CASES = [(name, variant) for name in TRAINED_HERE for variant in (VARIANTS if ALGORITHMS[name].variants else (None,))]
CASE_IDS = [name if variant is None else f"{name}-{variant}" for name, variant in CASES]
# standard MAPPO learns from batches of 10 episodes by default: 3 (and 2 epochs) give a short run several
BATCHED = {("mappo", "standard"): {"batch_episodes": 3, "epochs": 2}}


def case_config(case, **kw):
    """The config of ``case`` = (algo, variant) on Easy, with ``kw``."""
    name, variant = case
    variant_kw = {} if variant is None else {"variant": variant}
    return CONFIGS[name](**{"mode": "easy", **BATCHED.get(case, {}), **variant_kw, **kw})
