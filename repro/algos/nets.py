"""The pieces the algorithms' networks and updates share: seeded linear layers, the NumPy acting policy of a
two-hidden-layer MLP, a categorical policy's log-probabilities and entropy, and one clipped optimiser step.

Acting is a NumPy forward (weights copied once per update; BLAS matmuls plus one numba kernel for head,
mask, softmax and sampling) driven by uniforms from the run's torch generator (DECISIONS.md §1).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit
from torch import nn

MASKED_LOGIT = -1e8  # the logit of a masked (invalid) action


def linear(n_in: int, n_out: int, generator: torch.Generator) -> nn.Linear:
    """nn.Linear with PyTorch's default init U(+-1/sqrt(fan_in)), drawn from ``generator``."""
    # built on the meta device (no data, so no draw from the global RNG), then given real parameters: what
    # torch.nn.utils.skip_init does, without its to_empty, whose first call costs a second of torch set-up
    layer = nn.Linear(n_in, n_out, device="meta")
    bound = 1.0 / np.sqrt(n_in)
    layer.weight = nn.Parameter(torch.empty(n_out, n_in).uniform_(-bound, bound, generator=generator))
    layer.bias = nn.Parameter(torch.empty(n_out).uniform_(-bound, bound, generator=generator))
    return layer


def log_prob(logits: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """log pi(a|s) (B,) of the actions (B,) under the softmax of ``logits`` (B, 5)."""
    return torch.log_softmax(logits, dim=-1).gather(1, actions[:, None]).squeeze(1)


def entropy(logits: torch.Tensor) -> torch.Tensor:
    """Mean entropy of the softmax policies of ``logits`` (B, 5)."""
    logp = torch.log_softmax(logits, dim=-1)
    return -(logp.exp() * logp).sum(dim=-1).mean()


def clipped_step(optimizer: torch.optim.Optimizer, loss: torch.Tensor, module: nn.Module, grad_clip: float) -> None:
    """One optimiser step on ``loss`` with the gradient norm of ``module``'s parameters clipped to ``grad_clip``."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(module.parameters(), grad_clip)
    optimizer.step()


class NumpyMLPPolicy:
    """The actor of a two-hidden-layer MLP on NumPy arrays: logits = relu(relu(x w1 + b1) w2 + b2) w3 + b3.

    A subclass's ``sync(net)`` copies a torch network's weights into ``w1, b1, w2, b2, w3, b3``.  The two
    big layers are BLAS matmuls and the rest (bias, ReLU, actor head, mask, softmax, sampling) is one
    compiled kernel.  ``act`` samples by inverting the masked softmax's CDF at the given uniforms: a
    masked action has probability exactly 0 and is never returned.
    """

    def __init__(self, net):
        self.sync(net)

    def sync(self, net) -> None:
        raise NotImplementedError

    def _sample(self, obs: np.ndarray, mask: np.ndarray, u: np.ndarray):
        n = obs.shape[0]
        h = obs.reshape(n, self.w1.shape[0]) @ self.w1
        _bias_relu(h, self.b1)
        h = h @ self.w2
        logits = np.empty((n, self.w3.shape[1]), np.float64)
        actions = np.empty(n, np.int64)
        _head_sample(h, self.b2, self.w3, self.b3, mask, u, logits, actions)
        return logits, actions

    def logits(self, obs: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Actor logits (n, 5), masked ones set to -1e8."""
        if mask is None:
            mask = np.ones((obs.shape[0], self.w3.shape[1]), bool)
        return self._sample(obs, mask, np.zeros(obs.shape[0]))[0]

    def act(self, obs: np.ndarray, mask: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One action per agent, sampled from the masked softmax with uniforms ``u`` in [0, 1)."""
        return self._sample(obs, mask, u)[1]


@njit(cache=True)
def _bias_relu(h, b):
    for i in range(h.shape[0]):
        for j in range(h.shape[1]):
            v = h[i, j] + b[j]
            h[i, j] = v if v > 0.0 else 0.0


@njit(cache=True)
def _head_sample(h, b2, w3, b3, mask, u, logits, actions):
    """logits = relu(h + b2) @ w3 + b3, masked to -1e8; actions = inverse CDF of softmax(logits) at u."""
    n, m = h.shape
    k = w3.shape[1]
    p = np.empty(k)
    for i in range(n):
        for a in range(k):
            logits[i, a] = b3[a]
        for j in range(m):
            v = h[i, j] + b2[j]
            if v > 0.0:
                for a in range(k):
                    logits[i, a] += v * w3[j, a]
        top = MASKED_LOGIT
        for a in range(k):
            if not mask[i, a]:
                logits[i, a] = MASKED_LOGIT
            top = max(top, logits[i, a])
        total = 0.0
        for a in range(k):
            p[a] = math.exp(logits[i, a] - top)  # exactly 0 for a masked action (unless all are masked)
            total += p[a]
        threshold = u[i] * total
        cdf = 0.0
        chosen = -1
        for a in range(k):
            if p[a] > 0.0:
                cdf += p[a]
                chosen = a
                if cdf > threshold:
                    break
        actions[i] = chosen
