"""MAACKTR, the paper's MARL benchmark, in two variants (``MAACKTRConfig.variant``; DECISIONS.md §5, revised).

CleanRL-style, top to bottom: config -> network -> acting -> loss -> updates (learners).

Both variants: MAA2C's plain shared actor-critic (25 -> 128 ReLU -> 128 ReLU -> actor 5 / critic 1), shared by
every CAV, softmax over all 5 actions (no masking), MA2C's A2C loss -mean(log pi(a|s) (G - V).detach())
- 0.01 H + 1.0 MSE(V, G) with G the Monte-Carlo return of reward / 20, gradient-norm clip 5, then a K-FAC
step (:mod:`repro.algos.kfac`: momentum 0.9, stat decay 0.99, kl_clip 0.001, damping 0.01, statistics
every step, eigendecomposition every 10) preceded on a statistics step by the Fisher pass: backward of
mean(log pi(a|s)) - 1.0 MSE(V, (V + N(0, 1)).detach()) records the Kronecker factors (the noise from the
run's own generator, stream 4); the global reward, no supervisor (DECISIONS.md §5).

- ``standard`` (the default): ACKTR (Wu et al. 2017) at K-FAC's published step size lr 0.25, one K-FAC step
  per episode on the transitions of all agents (as MAA2C's one A2C update per episode);
- ``coded``: as the authors' public code does it (reference-code.md §7.4), bit-identical to the runs cached
  before the variants existed: lr 5e-4 (500 times below the published step size: the policy never leaves
  uniform) and one K-FAC step per agent per episode, each on that agent's transitions.

The training loop, run directory, evaluation and determinism are :mod:`repro.algos.trainer`'s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from repro.algos import trainer
from repro.algos.config import MAACKTRConfig as TrainConfig
from repro.algos.evaluate import EpisodeBuffer, policy_generator
from repro.algos.kfac import KFAC
from repro.algos.losses import a2c_loss
from repro.algos.maa2c import ActorCritic, NumpyPolicy, load_policy
from repro.algos.returns import agent_batches, episode_batch

__all__ = ["MAACKTR", "ActorCritic", "StandardMAACKTR", "TrainConfig", "fisher_loss", "load_policy", "train"]

STREAM_FISHER = 4  # the Fisher pass's N(0, 1) value noise (streams 0-3: repro.algos.evaluate)


# --- 1. config: repro.algos.config.MAACKTRConfig (torch-free) -----------------------------------------
# --- 2. network: repro.algos.maa2c.ActorCritic -----------------------------------------------------------
# --- 3. acting: repro.algos.maa2c.NumpyPolicy (unmasked), load_policy -----------------------------------


# --- 4. loss ------------------------------------------------------------------------------------------------
def fisher_loss(logits: torch.Tensor, values: torch.Tensor, actions: torch.Tensor, noise: torch.Tensor,
                vf_fisher_coef: float) -> torch.Tensor:
    """The Fisher pass's loss: mean(log pi(a|s)) - vf_fisher_coef * mean((V - (V + noise).detach())^2)."""
    logp = torch.log_softmax(logits, dim=-1).gather(1, actions[:, None]).squeeze(1)
    sampled = (values + noise).detach()
    return logp.mean() - vf_fisher_coef * (values - sampled).pow(2).mean()


# --- 5. updates -------------------------------------------------------------------------------------------
class MAACKTR:
    """Coded: the learner for :func:`repro.algos.trainer.train`: the network, K-FAC and the Fisher noise
    stream; one K-FAC step per agent."""

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.net = trainer.init_network(cfg, ActorCritic)
        self.optimizer = KFAC([self.net.fc1, self.net.fc2, self.net.actor, self.net.critic], lr=cfg.lr,
                              momentum=cfg.momentum, stat_decay=cfg.stat_decay, kl_clip=cfg.kl_clip,
                              damping=cfg.damping, weight_decay=cfg.weight_decay, stats_every=cfg.stats_every,
                              eigen_every=cfg.eigen_every)
        self.noise = policy_generator(cfg.seed, STREAM_FISHER)
        self.policy = NumpyPolicy(self.net)

    def update(self, buf: EpisodeBuffer) -> tuple[float, float]:
        """One Fisher pass and one K-FAC step per agent; returns (mean loss, mean entropy) over agents."""
        losses, entropies = [], []
        for obs, actions, returns in agent_batches(buf, self.cfg):
            loss, entropy = self._kfac_step(obs, actions, returns)
            losses.append(loss)
            entropies.append(entropy)
        self.policy.sync(self.net)
        return float(np.mean(losses)), float(np.mean(entropies))

    def _kfac_step(self, obs: torch.Tensor, actions: torch.Tensor, returns: torch.Tensor) -> tuple[float, float]:
        """The Fisher pass (on a statistics step) and one K-FAC step of the A2C loss on these transitions."""
        cfg, net, opt = self.cfg, self.net, self.optimizer
        stats = opt.stats_due  # the forward below records the input factors on a statistics step
        logits, values = net(obs)
        if stats:
            noise = torch.randn(values.shape, generator=self.noise, dtype=values.dtype)
            opt.zero_grad()
            with opt.fisher_pass():
                fisher_loss(logits, values, actions, noise, cfg.vf_fisher_coef).backward(retain_graph=True)
        loss, pieces = a2c_loss(logits, values, actions, returns, cfg.entropy_coef, cfg.value_coef)
        opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
        opt.step()
        return float(loss.detach()), float(pieces["entropy"])

    def state_dict(self) -> dict:
        return {"model": self.net.state_dict(), "optimizer": self.optimizer.state_dict(),
                "fisher_generator": self.noise.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.noise.set_state(state["fisher_generator"])
        self.policy.sync(self.net)


class StandardMAACKTR(MAACKTR):
    """Standard: one K-FAC step per episode on all agents' transitions (MAA2C's batch, unmasked)."""

    def update(self, buf: EpisodeBuffer) -> tuple[float, float]:
        obs, _, actions, returns = episode_batch(buf, self.cfg)
        out = self._kfac_step(obs, actions, returns)
        self.policy.sync(self.net)
        return out


LEARNERS = {"standard": StandardMAACKTR, "coded": MAACKTR}


def train(cfg: TrainConfig, run_dir, progress: bool = True, stop_after: int | None = None) -> Path:
    """Train MAACKTR ``cfg`` (its variant) into ``run_dir`` (see :func:`repro.algos.trainer.train`)."""
    return trainer.train(cfg, run_dir, LEARNERS[cfg.variant], progress, stop_after)
