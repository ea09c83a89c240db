"""BenchMARL's MAPPO actor as a policy of our protocol (torch only: a cached run is tested without the extra).

BenchMARL's default actor is an MLP shared by the agents (``share_policy_params``): 25 -> 256 -> 256 -> 5 with
Tanh activations (``conf/model/layers/mlp.yaml``), whose outputs are the logits of a categorical policy.
model.pt holds it as the ``state_dict`` of :func:`actor_network` (keys ``0.*``, ``2.*``, ``4.*``).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from repro.scenario import N_ACTIONS


def actor_network(n_obs: int, hidden: int) -> nn.Sequential:
    """The actor's layers, as BenchMARL's MLP builds them (weights are loaded, never initialised here)."""
    return nn.Sequential(nn.Linear(n_obs, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(),
                         nn.Linear(hidden, N_ACTIONS))


def sample_categorical(logits: np.ndarray, u: np.ndarray) -> np.ndarray:
    """One action per row of ``logits`` (n, 5): the inverse CDF of the softmax at the uniforms ``u`` (n,), the
    rule of our NumPy policies (repro.algos.nets._head_sample: the first action whose CDF exceeds u x total)."""
    p = np.exp(logits - logits.max(axis=1, keepdims=True))
    cdf = np.cumsum(p, axis=1)
    return np.argmax(cdf > u[:, None] * cdf[:, -1:], axis=1).astype(np.int64)


class BenchMARLPolicy:
    """``act(obs, mask, uniforms)``: the actor's softmax over all 5 actions (no masking, as BenchMARL trained
    it on the merge task), sampled with our uniforms; the observations are flattened as the task feeds them."""

    def __init__(self, actor: nn.Sequential):
        self.actor = actor.eval()

    @classmethod
    def from_state_dict(cls, state: dict) -> BenchMARLPolicy:
        hidden, n_obs = state["0.weight"].shape
        actor = actor_network(n_obs, hidden)
        actor.load_state_dict(state)
        return cls(actor)

    def logits(self, obs: np.ndarray) -> np.ndarray:
        x = torch.from_numpy(np.ascontiguousarray(obs, np.float32).reshape(obs.shape[0], -1))
        with torch.no_grad():
            return self.actor(x).double().numpy()

    def act(self, obs: np.ndarray, mask: np.ndarray, u: np.ndarray) -> np.ndarray:
        return sample_categorical(self.logits(obs), np.asarray(u, np.float64))


def load_policy(model_path) -> BenchMARLPolicy:
    """The actor of a benchmarl-mappo run's model.pt."""
    return BenchMARLPolicy.from_state_dict(torch.load(model_path, weights_only=True))
