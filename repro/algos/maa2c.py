"""MAA2C, the paper's first MARL benchmark (§V-D): MA2C's A2C on a plain MLP, without masking.

CleanRL-style, top to bottom: config -> network -> acting -> loss -> learner.  The recipe is
DECISIONS.md §5: the A2C of §3 (:mod:`repro.algos.ma2c`) with

- network: one actor-critic shared by every CAV, plain trunk 25 -> 128 ReLU -> 128 ReLU -> actor logits
  (5) and critic V(s) (1) (the flattened 5 x 5 observation, no state split);
- no action masking: the policy samples from all 5 actions (the env ignores an impossible lane change
  and clips FASTER/SLOWER at the speed limits, as the authors' MDPVehicle does);
- the global reward (mean over CAVs), no safety supervisor, from scratch (no curriculum);
- everything else as MA2C: loss -log pi(a|s) (G - V) - 0.01 H + 1.0 MSE(V, G) with Monte-Carlo returns of
  reward / 20, RMSprop (lr 5e-4, alpha 0.99, eps 1e-5), gradient-norm clip 5, one update per episode on
  all agents' transitions.

The training loop, run directory, evaluation and determinism (no global RNG) are
:mod:`repro.algos.trainer`'s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from repro.algos import ma2c, trainer
from repro.algos.config import MAA2CConfig as TrainConfig
from repro.algos.nets import NumpyMLPPolicy, linear

__all__ = ["MAA2C", "ActorCritic", "NumpyPolicy", "TrainConfig", "load_policy", "train"]


# --- 1. config: repro.algos.config.MAA2CConfig (torch-free) -------------------------------------------


# --- 2. network -------------------------------------------------------------------------------------------
class ActorCritic(nn.Module):
    """Plain shared actor-critic (also MAACKTR's network). Input: observations (B, 5, 5), flattened."""

    def __init__(self, generator: torch.Generator | None = None):
        super().__init__()
        g = generator if generator is not None else torch.Generator().manual_seed(0)
        self.fc1 = linear(25, 128, g)
        self.fc2 = linear(128, 128, g)
        self.actor = linear(128, 5, g)
        self.critic = linear(128, 1, g)

    def forward(self, obs: torch.Tensor):
        """(logits (B, 5), V (B,)) over all 5 actions."""
        h = torch.relu(self.fc2(torch.relu(self.fc1(obs.reshape(obs.shape[0], 25)))))
        return self.actor(h), self.critic(h).squeeze(-1)


# --- 3. acting: NumPy forward of the plain MLP, unmasked ------------------------------------------------
class NumpyPolicy(NumpyMLPPolicy):
    """The actor of a plain MLP with layers ``fc1``, ``fc2``, ``actor`` (this ActorCritic, MAPPO's actor).

    No masking: ``act`` ignores the env's mask and samples from the softmax over all 5 actions.
    """

    def sync(self, net: nn.Module) -> None:
        def np32(t):
            return t.detach().cpu().numpy().astype(np.float32)

        self.w1, self.b1 = np.ascontiguousarray(np32(net.fc1.weight).T), np32(net.fc1.bias)
        self.w2, self.b2 = np.ascontiguousarray(np32(net.fc2.weight).T), np32(net.fc2.bias)
        self.w3, self.b3 = np.ascontiguousarray(np32(net.actor.weight).T), np32(net.actor.bias)

    def act(self, obs: np.ndarray, mask: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self._sample(obs, np.ones((obs.shape[0], self.w3.shape[1]), bool), u)[1]


def load_policy(model_path) -> NumpyPolicy:
    net = ActorCritic()
    net.load_state_dict(torch.load(model_path, weights_only=True))
    return NumpyPolicy(net)


# --- 4. loss: A2C's (repro.algos.losses.a2c_loss on returns.episode_batch), unmasked --------------------------


# --- 5. learner: MA2C's, with this network -----------------------------------------------------------
class MAA2C(ma2c.MA2C):
    """MA2C's learner on the plain network, unmasked."""

    network_class = ActorCritic
    policy_class = NumpyPolicy
    masked = False


def train(cfg: TrainConfig, run_dir, progress: bool = True, stop_after: int | None = None) -> Path:
    """Train MAA2C ``cfg`` into ``run_dir`` (see :func:`repro.algos.trainer.train`)."""
    return trainer.train(cfg, run_dir, MAA2C, progress, stop_after)
