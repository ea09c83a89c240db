"""MA2C, the paper's baseline ("bs"): one actor-critic shared by every CAV, with invalid-action masking.

CleanRL-style, top to bottom: config -> network -> acting -> loss -> update.  The recipe is
DECISIONS.md §3 (paper §III-B/C, Fig. 4, Algorithm 2):

- network: presence (5) -> 32, positions (10) -> 64, speeds (10) -> 64, ReLU each, concat (160) -> 128
  ReLU -> actor logits (5) and critic V(s) (1); invalid actions' logits set to -1e8 before the softmax
  (sized from the observation: N = 8 vehicles with two through lanes gives 8 -> 32, 16 -> 64, 16 -> 64);
- loss: -log pi(a|s) * (G - V) (advantage detached) - 0.01 * entropy + 1.0 * MSE(V, G), with G the
  Monte-Carlo return of reward / 20 per agent over the episode (time limit terminal, bootstrap 0);
- RMSprop (lr 5e-4, alpha 0.99, eps 1e-5), gradient-norm clip 5, ONE update per training episode over
  all agents' transitions; the buffer stores the EXECUTED action (the supervisor's where it replaced one).

Acting is :class:`repro.algos.nets.NumpyMLPPolicy` with the three encoders fused into one block matrix; the
update is one vectorised torch pass per episode.  The training loop (run directory, checkpoint and resume,
evaluation, determinism) is :mod:`repro.algos.trainer`'s; the loss (:func:`repro.algos.losses.a2c_loss`, which
MAA2C and MAACKTR share) and its batch (:func:`repro.algos.returns.episode_batch`) are the shared modules'.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from repro.algos import trainer
from repro.algos.config import TrainConfig
from repro.algos.evaluate import EpisodeBuffer
from repro.algos.losses import a2c_loss
from repro.algos.nets import MASKED_LOGIT, NumpyMLPPolicy, clipped_step, linear
from repro.algos.returns import episode_batch

__all__ = ["MA2C", "ActorCritic", "NumpyPolicy", "TrainConfig", "load_policy", "train", "update"]


# --- 1. config: repro.algos.config.TrainConfig (torch-free, so the CLI imports it cheaply) ----------


# --- 2. network (paper Fig. 4) ------------------------------------------------------------------------
class ActorCritic(nn.Module):
    """State-split shared actor-critic. Input: observations (B, N, 5) rows [presence, x, y, vx, vy] of
    N = ``n_obs`` vehicles (5; 8 with two through lanes)."""

    def __init__(self, generator: torch.Generator | None = None, n_obs: int = 5):
        super().__init__()
        g = generator if generator is not None else torch.Generator().manual_seed(0)
        self.n_obs = n_obs
        self.presence = linear(n_obs, 32, g)
        self.positions = linear(2 * n_obs, 64, g)
        self.speeds = linear(2 * n_obs, 64, g)
        self.trunk = linear(160, 128, g)
        self.actor = linear(128, 5, g)
        self.critic = linear(128, 1, g)

    def forward(self, obs: torch.Tensor, mask: torch.Tensor | None = None):
        """(masked logits (B, 5), V (B,)); masked-out actions get logit -1e8."""
        b, n2 = obs.shape[0], 2 * self.n_obs
        h = torch.cat([torch.relu(self.presence(obs[:, :, 0])),
                       torch.relu(self.positions(obs[:, :, 1:3].reshape(b, n2))),
                       torch.relu(self.speeds(obs[:, :, 3:5].reshape(b, n2)))], dim=1)
        h = torch.relu(self.trunk(h))
        logits = self.actor(h)
        if mask is not None:
            logits = logits.masked_fill(~mask, MASKED_LOGIT)
        return logits, self.critic(h).squeeze(-1)


# --- 3. acting: NumPy forward, sampled with the torch generator's uniforms ------------------------------
class NumpyPolicy(NumpyMLPPolicy):
    """The actor of an :class:`ActorCritic`: the presence/position/speed encoders act on disjoint parts of
    the flattened observation, so they are one (5 N -> 160) block matrix."""

    def sync(self, net: ActorCritic) -> None:
        sd = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in net.state_dict().items()}
        n_obs = sd["presence.weight"].shape[1]
        w1 = np.zeros((5 * n_obs, 160), np.float32)
        for j in range(n_obs):  # flat index of obs[j, c] is 5 * j + c
            w1[5 * j, 0:32] = sd["presence.weight"][:, j]
            for c in (1, 2):
                w1[5 * j + c, 32:96] = sd["positions.weight"][:, 2 * j + c - 1]
            for c in (3, 4):
                w1[5 * j + c, 96:160] = sd["speeds.weight"][:, 2 * j + c - 3]
        self.w1 = w1
        self.b1 = np.concatenate([sd["presence.bias"], sd["positions.bias"], sd["speeds.bias"]])
        self.w2, self.b2 = np.ascontiguousarray(sd["trunk.weight"].T), sd["trunk.bias"]
        self.w3, self.b3 = np.ascontiguousarray(sd["actor.weight"].T), sd["actor.bias"]


def load_policy(model_path) -> NumpyPolicy:
    """The acting policy of a saved :class:`ActorCritic` (its size read from the saved observation), straight
    from the state dict: building the torch module first (``skip_init``) costs seconds of torch's meta-tensor
    set-up on a cold start, most of a scene figure's time, and the acting arrays are the same."""
    return NumpyPolicy(_Weights(torch.load(model_path, weights_only=True)))


class _Weights:
    """What ``NumpyPolicy.sync`` reads of a network: its state dict."""

    def __init__(self, state: dict):
        self._state = state

    def state_dict(self) -> dict:
        return self._state


# --- 4. loss: repro.algos.losses.a2c_loss on repro.algos.returns.episode_batch ----------------------------
def update(net: nn.Module, optimizer: torch.optim.Optimizer, buf: EpisodeBuffer, cfg, masked: bool = True):
    """One gradient step on one episode's transitions of all agents; returns (loss, entropy).
    ``masked=False`` (MAA2C): the policy is the softmax over all 5 actions."""
    obs, mask, actions, returns = episode_batch(buf, cfg)
    logits, values = net(obs, mask) if masked else net(obs)
    loss, pieces = a2c_loss(logits, values, actions, returns, cfg.entropy_coef, cfg.value_coef)
    clipped_step(optimizer, loss, net, cfg.grad_clip)
    return float(loss.detach()), float(pieces["entropy"])


# --- 5. learner -------------------------------------------------------------------------------------------
class MA2C:
    """MA2C's learner for :func:`repro.algos.trainer.train`: the network, its RMSprop, and the NumPy policy
    acting with it.  MAA2C subclasses it with another network and policy class and ``masked = False``."""

    network_class = ActorCritic
    policy_class = NumpyPolicy
    masked = True

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.net = trainer.init_network(cfg, self.network_class)
        self.optimizer = torch.optim.RMSprop(self.net.parameters(), lr=cfg.lr, alpha=cfg.rms_alpha,
                                             eps=cfg.rms_eps)
        self.policy = self.policy_class(self.net)

    def update(self, buf: EpisodeBuffer) -> tuple[float, float]:
        out = update(self.net, self.optimizer, buf, self.cfg, self.masked)
        self.policy.sync(self.net)
        return out

    def state_dict(self) -> dict:
        return {"model": self.net.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.policy.sync(self.net)


def train(cfg: TrainConfig, run_dir, progress: bool = True, stop_after: int | None = None) -> Path:
    """Train MA2C ``cfg`` into ``run_dir`` (see :func:`repro.algos.trainer.train`)."""
    return trainer.train(cfg, run_dir, MA2C, progress, stop_after)
