"""The policy-gradient losses the algorithms share, each defined once: A2C's (MA2C, MAA2C, MAACKTR) and PPO's
clipped surrogate (both MAPPO variants).  An algorithm's own loss stays in its file (MAACKTR's Fisher pass,
standard MAPPO's clipped value loss); the targets they learn from are :mod:`repro.algos.returns`'."""

from __future__ import annotations

import torch


def a2c_loss(logits: torch.Tensor, values: torch.Tensor, actions: torch.Tensor, returns: torch.Tensor,
             entropy_coef: float, value_coef: float):
    """Loss = mean(-log pi(a|s) A) - entropy_coef * mean(H) + value_coef * mean((V - G)^2), A = G - V
    detached.  Returns (loss, {"policy", "entropy", "value", "advantage"}) with the pieces detached."""
    logp = torch.log_softmax(logits, dim=-1)
    p = logp.exp()
    advantage = (returns - values).detach()
    policy_loss = -(logp.gather(1, actions[:, None]).squeeze(1) * advantage).mean()
    entropy = -(p * logp).sum(dim=-1).mean()
    value_loss = (values - returns).pow(2).mean()
    loss = policy_loss - entropy_coef * entropy + value_coef * value_loss
    return loss, {"policy": policy_loss.detach(), "entropy": entropy.detach(), "value": value_loss.detach(),
                  "advantage": advantage}


def ppo_clip_loss(logp: torch.Tensor, old_logp: torch.Tensor, advantage: torch.Tensor, clip_eps: float):
    """-mean(min(ratio A, clip(ratio, 1 - eps, 1 + eps) A)) with ratio = exp(logp - old_logp)."""
    ratio = torch.exp(logp - old_logp)
    clipped = torch.clamp(ratio, 1.0 - clip_eps, 1.0 + clip_eps)
    return -torch.min(ratio * advantage, clipped * advantage).mean()
