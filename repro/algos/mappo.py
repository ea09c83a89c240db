"""MAPPO, the paper's MARL benchmark as the authors' public code does it (reference-code.md §7.3).

CleanRL-style, top to bottom: config -> network -> acting -> loss -> update -> training loop.

- networks, shared by every CAV: actor 25 -> 128 ReLU -> 128 ReLU -> 5 (softmax over all 5 actions: no
  masking); critic Q(s, a): 25 -> 128 ReLU, concatenated with the one-hot action (133) -> 128 ReLU -> 1;
  an old-policy actor and a target critic, hard-copied from the live ones after every 3rd update;
- per episode, for each agent j in turn (one actor and one critic RMSprop step each, gradient-norm clip 5):
  A = G_j - Q_target(s_j, a_j), ratio = pi(a_j|s_j) / pi_old(a_j|s_j), actor loss
  -mean(min(ratio A, clip(ratio, 0.8, 1.2) A)) (no entropy term, no GAE, no advantage normalisation),
  critic loss MSE(Q(s_j, a_j), G_j), with G the Monte-Carlo return of reward / 20 (time limit terminal);
- RMSprop lr 5e-4 (actor and critic), alpha 0.99, eps 1e-8 (torch's default: the authors do not pass the
  ini's 1e-5); the global reward, no supervisor (DECISIONS.md §5).

The rollout stores the sampled (proposed) action; without a supervisor it is the executed one.  The
training loop, run directory, evaluation and determinism are MA2C's (:func:`repro.algos.ma2c.train_run`).
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import torch
from torch import nn

from repro.algos import ma2c
from repro.algos.config import MAPPOConfig as TrainConfig
from repro.algos.evaluate import N_ACTIONS, EpisodeBuffer
from repro.algos.ma2c import _linear, discounted_returns
from repro.algos.maa2c import NumpyPolicy

__all__ = ["Actor", "MAPPONet", "QCritic", "TrainConfig", "load_policy", "ppo_clip_loss", "train"]


# --- 1. config: repro.algos.config.MAPPOConfig (torch-free) -------------------------------------------


# --- 2. networks --------------------------------------------------------------------------------------------
class Actor(nn.Module):
    """Policy 25 -> 128 -> 128 -> 5 (layer names as MAA2C's, so its NumPy policy acts with it)."""

    def __init__(self, generator: torch.Generator):
        super().__init__()
        self.fc1 = _linear(25, 128, generator)
        self.fc2 = _linear(128, 128, generator)
        self.actor = _linear(128, N_ACTIONS, generator)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Logits (B, 5) over all 5 actions."""
        return self.actor(torch.relu(self.fc2(torch.relu(self.fc1(obs.reshape(obs.shape[0], 25))))))


class QCritic(nn.Module):
    """Q(s, a): the state through 25 -> 128, then with the one-hot action 133 -> 128 -> 1."""

    def __init__(self, generator: torch.Generator):
        super().__init__()
        self.fc1 = _linear(25, 128, generator)
        self.fc2 = _linear(128 + N_ACTIONS, 128, generator)
        self.value = _linear(128, 1, generator)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q (B,) of the actions (B,) int64."""
        h = torch.relu(self.fc1(obs.reshape(obs.shape[0], 25)))
        onehot = nn.functional.one_hot(actions, N_ACTIONS).to(h.dtype)
        return self.value(torch.relu(self.fc2(torch.cat([h, onehot], dim=1)))).squeeze(-1)


class MAPPONet(nn.Module):
    """Actor and critic (initialised in that order from one generator); its state_dict is model.pt."""

    def __init__(self, generator: torch.Generator | None = None):
        super().__init__()
        g = generator if generator is not None else torch.Generator().manual_seed(0)
        self.policy = Actor(g)
        self.q = QCritic(g)


# --- 3. acting: MAA2C's unmasked NumPy policy on the actor --------------------------------------------------
def load_policy(model_path) -> NumpyPolicy:
    net = MAPPONet()
    net.load_state_dict(torch.load(model_path, weights_only=True))
    return NumpyPolicy(net.policy)


# --- 4. loss ------------------------------------------------------------------------------------------------
def ppo_clip_loss(logp: torch.Tensor, old_logp: torch.Tensor, advantage: torch.Tensor, clip_eps: float):
    """-mean(min(ratio A, clip(ratio, 1 - eps, 1 + eps) A)) with ratio = exp(logp - old_logp)."""
    ratio = torch.exp(logp - old_logp)
    clipped = torch.clamp(ratio, 1.0 - clip_eps, 1.0 + clip_eps)
    return -torch.min(ratio * advantage, clipped * advantage).mean()


def agent_batches(buf: EpisodeBuffer, cfg):
    """Per agent j: (observations (T, 5, 5), actions (T,), returns G (T,)) of one episode, with G the
    Monte-Carlo return of reward / reward_scale (bootstrap 0 at the last step)."""
    T, n = buf.steps, buf.n_cav
    returns = discounted_returns(buf.rewards[:T, :n] / cfg.reward_scale, cfg.gamma).astype(np.float32)
    return [(torch.from_numpy(buf.obs[:T, j].copy()), torch.from_numpy(buf.actions[:T, j].copy()),
             torch.from_numpy(returns[:, j].copy())) for j in range(n)]


def _log_prob(logits: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    return torch.log_softmax(logits, dim=-1).gather(1, actions[:, None]).squeeze(1)


def _entropy(logits: torch.Tensor) -> torch.Tensor:
    logp = torch.log_softmax(logits, dim=-1)
    return -(logp.exp() * logp).sum(dim=-1).mean()


# --- 5. update and training loop ----------------------------------------------------------------------------
class MAPPO:
    """The learner for :func:`repro.algos.ma2c.train_run`: live and target networks, two RMSprops."""

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.net = ma2c.init_network(cfg, MAPPONet)
        self.target = copy.deepcopy(self.net)  # old policy and target critic
        self.target.requires_grad_(False)
        self.actor_optimizer = torch.optim.RMSprop(self.net.policy.parameters(), lr=cfg.lr, alpha=cfg.rms_alpha,
                                                   eps=cfg.rms_eps)
        self.critic_optimizer = torch.optim.RMSprop(self.net.q.parameters(), lr=cfg.critic_lr,
                                                    alpha=cfg.rms_alpha, eps=cfg.rms_eps)
        self.updates = 0
        self.policy = NumpyPolicy(self.net.policy)

    def update(self, buf: EpisodeBuffer) -> tuple[float, float]:
        """One actor and one critic step per agent; the targets refresh after every 3rd update.
        Returns (mean over agents of actor + critic loss, mean policy entropy)."""
        cfg, net = self.cfg, self.net
        losses, entropies = [], []
        for obs, actions, returns in agent_batches(buf, cfg):
            with torch.no_grad():
                advantage = returns - self.target.q(obs, actions)
                old_logp = _log_prob(self.target.policy(obs), actions)
            logits = net.policy(obs)
            actor_loss = ppo_clip_loss(_log_prob(logits, actions), old_logp, advantage, cfg.clip_eps)
            _step(self.actor_optimizer, actor_loss, net.policy, cfg.grad_clip)
            critic_loss = (net.q(obs, actions) - returns).pow(2).mean()
            _step(self.critic_optimizer, critic_loss, net.q, cfg.grad_clip)
            losses.append(float(actor_loss.detach()) + float(critic_loss.detach()))
            entropies.append(float(_entropy(logits.detach())))
        self.updates += 1
        if self.updates % cfg.target_update_every == 0:
            self.target.load_state_dict(net.state_dict())
        self.policy.sync(net.policy)
        return float(np.mean(losses)), float(np.mean(entropies))

    def state_dict(self) -> dict:
        return {"model": self.net.state_dict(), "target": self.target.state_dict(),
                "optimizer": {"actor": self.actor_optimizer.state_dict(),
                              "critic": self.critic_optimizer.state_dict()},
                "updates": self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["model"])
        self.target.load_state_dict(state["target"])
        self.actor_optimizer.load_state_dict(state["optimizer"]["actor"])
        self.critic_optimizer.load_state_dict(state["optimizer"]["critic"])
        self.updates = int(state["updates"])
        self.policy.sync(self.net.policy)


def _step(optimizer: torch.optim.Optimizer, loss: torch.Tensor, module: nn.Module, grad_clip: float) -> None:
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(module.parameters(), grad_clip)
    optimizer.step()


def train(cfg: TrainConfig, run_dir, progress: bool = True, stop_after: int | None = None) -> Path:
    """Train MAPPO ``cfg`` into ``run_dir`` (see :func:`repro.algos.ma2c.train_run`)."""
    return ma2c.train_run(cfg, run_dir, MAPPO, progress, stop_after)
