"""MAPPO's ``coded`` variant (``MAPPOConfig(variant="coded")``; DECISIONS.md §5, revised): as the authors'
public code does it (reference-code.md §7.3), bit-identical to the runs cached before the variants existed.
Its actor and clipped surrogate loss are also the standard variant's (:mod:`repro.algos.mappo`).

CleanRL-style, top to bottom: networks -> loss -> update (learner).

- networks, shared by every CAV: actor 25 -> 128 ReLU -> 128 ReLU -> 5 (softmax over all 5 actions: no
  masking); critic Q(s, a): 25 -> 128 ReLU, concatenated with the one-hot action (133) -> 128 ReLU -> 1;
  an old-policy actor and a target critic, hard-copied from the live ones after every 3rd update;
- per episode, for each agent j in turn (one actor and one critic RMSprop step each, gradient-norm clip 5):
  A = G_j - Q_target(s_j, a_j), ratio = pi(a_j|s_j) / pi_old(a_j|s_j), actor loss
  -mean(min(ratio A, clip(ratio, 0.8, 1.2) A)) (no entropy term, no GAE, no advantage normalisation),
  critic loss MSE(Q(s_j, a_j), G_j), with G the Monte-Carlo return of reward / 20 (time limit terminal);
- RMSprop lr 5e-4 (actor and critic), alpha 0.99, eps 1e-8 (torch's default: the authors do not pass the
  ini's 1e-5).

The global reward, no supervisor (DECISIONS.md §5); the training loop is :mod:`repro.algos.trainer`'s.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

from repro.algos import trainer
from repro.algos.config import MAPPOConfig
from repro.algos.evaluate import EpisodeBuffer
from repro.algos.losses import ppo_clip_loss
from repro.algos.maa2c import NumpyPolicy
from repro.algos.nets import clipped_step, entropy, linear, log_prob
from repro.algos.returns import agent_batches
from repro.scenario import N_ACTIONS

OBS_DIM = 25  # the flattened 5 x 5 observation


# --- 1. networks --------------------------------------------------------------------------------------------
class Actor(nn.Module):
    """Policy 25 -> 128 -> 128 -> 5 (layer names as MAA2C's, so its NumPy policy acts with it)."""

    def __init__(self, generator: torch.Generator):
        super().__init__()
        self.fc1 = linear(OBS_DIM, 128, generator)
        self.fc2 = linear(128, 128, generator)
        self.actor = linear(128, N_ACTIONS, generator)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Logits (B, 5) over all 5 actions."""
        return self.actor(torch.relu(self.fc2(torch.relu(self.fc1(obs.reshape(obs.shape[0], OBS_DIM))))))


class QCritic(nn.Module):
    """Q(s, a), the state through 25 -> 128, then with the one-hot action 133 -> 128 -> 1."""

    def __init__(self, generator: torch.Generator):
        super().__init__()
        self.fc1 = linear(OBS_DIM, 128, generator)
        self.fc2 = linear(128 + N_ACTIONS, 128, generator)
        self.value = linear(128, 1, generator)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q (B,) of the actions (B,) int64."""
        h = torch.relu(self.fc1(obs.reshape(obs.shape[0], OBS_DIM)))
        onehot = nn.functional.one_hot(actions, N_ACTIONS).to(h.dtype)
        return self.value(torch.relu(self.fc2(torch.cat([h, onehot], dim=1)))).squeeze(-1)


class MAPPONet(nn.Module):
    """Actor and Q critic (initialised in that order from one generator); its state_dict is model.pt."""

    def __init__(self, generator: torch.Generator | None = None):
        super().__init__()
        g = generator if generator is not None else torch.Generator().manual_seed(0)
        self.policy = Actor(g)
        self.q = QCritic(g)


# --- 2. loss: repro.algos.losses.ppo_clip_loss --------------------------------------------------------------


# --- 3. update (learner) -----------------------------------------------------------------------------------
class MAPPO:
    """The learner for :func:`repro.algos.trainer.train`: live and target networks, two RMSprops."""

    def __init__(self, cfg: MAPPOConfig):
        self.cfg = cfg
        self.net = trainer.init_network(cfg, MAPPONet)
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
                old_logp = log_prob(self.target.policy(obs), actions)
            logits = net.policy(obs)
            actor_loss = ppo_clip_loss(log_prob(logits, actions), old_logp, advantage, cfg.clip_eps)
            clipped_step(self.actor_optimizer, actor_loss, net.policy, cfg.grad_clip)
            critic_loss = (net.q(obs, actions) - returns).pow(2).mean()
            clipped_step(self.critic_optimizer, critic_loss, net.q, cfg.grad_clip)
            losses.append(float(actor_loss.detach()) + float(critic_loss.detach()))
            entropies.append(float(entropy(logits.detach())))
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
