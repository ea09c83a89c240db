"""From an episode's rewards to the targets the updates learn from: Monte-Carlo returns, GAE, the running
ValueNorm of standard MAPPO, one episode's transitions per agent (the coded benchmarks' batches) and all agents'
as flat tensors with their returns (the A2C update's batch, :func:`episode_batch`)."""

from __future__ import annotations

import math

import numpy as np
import torch

from repro.algos.evaluate import EpisodeBuffer

VALUE_NORM_BETA = 0.99999  # ValueNorm's decay (Yu et al.'s), with its 1e-5 debiasing floor and 1e-2 variance floor


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Monte-Carlo returns G_t = r_t + gamma G_{t+1} along axis 0 (time), bootstrap 0 at the end."""
    r = np.asarray(rewards, dtype=np.float64)
    out = np.empty_like(r)
    acc = np.zeros(r.shape[1:], np.float64)
    for t in range(r.shape[0] - 1, -1, -1):
        acc = r[t] + gamma * acc
        out[t] = acc
    return out


def gae(rewards: np.ndarray, values: np.ndarray, gamma: float, lam: float) -> np.ndarray:
    """GAE advantages along axis 0 (time) of one episode: delta_t = r_t + gamma V_{t+1} - V_t with V = 0 after
    the last step (the episode ended: crash or time limit, both terminal), A_t = delta_t + gamma lam A_{t+1}."""
    r, v = np.asarray(rewards, np.float64), np.asarray(values, np.float64)
    out = np.empty_like(r)
    acc, v_next = np.zeros(r.shape[1:]), np.zeros(r.shape[1:])
    for t in range(r.shape[0] - 1, -1, -1):
        acc = r[t] + gamma * v_next - v[t] + gamma * lam * acc
        out[t], v_next = acc, v[t]
    return out


class ValueNorm:
    """Running mean and standard deviation of the value targets (Yu et al.'s ValueNorm): exponential moving
    averages of the batch mean and mean square with decay :data:`VALUE_NORM_BETA`, debiased; the critic learns
    normalised returns and its outputs are denormalised for GAE."""

    def __init__(self):
        self.mean = self.mean_sq = self.debias = 0.0

    def update(self, x: np.ndarray) -> None:
        b = VALUE_NORM_BETA
        self.mean = b * self.mean + (1 - b) * float(np.mean(x))
        self.mean_sq = b * self.mean_sq + (1 - b) * float(np.mean(np.square(x)))
        self.debias = b * self.debias + (1 - b)

    def stats(self) -> tuple[float, float]:
        """(mean, std) of the targets so far."""
        d = max(self.debias, 1e-5)
        mean = self.mean / d
        return mean, math.sqrt(max(self.mean_sq / d - mean * mean, 1e-2))

    def normalize(self, x):
        mean, std = self.stats()
        return (x - mean) / std

    def denormalize(self, x):
        mean, std = self.stats()
        return x * std + mean

    def state_dict(self) -> dict:
        return {"mean": self.mean, "mean_sq": self.mean_sq, "debias": self.debias}

    def load_state_dict(self, state: dict) -> None:
        self.mean, self.mean_sq, self.debias = float(state["mean"]), float(state["mean_sq"]), float(state["debias"])


def agent_batches(buf: EpisodeBuffer, cfg):
    """Per agent j, (observations (T, 5, 5), actions (T,), returns G (T,)) of one episode, with G the
    Monte-Carlo return of reward / reward_scale (bootstrap 0 at the last step)."""
    T, n = buf.steps, buf.n_cav
    returns = discounted_returns(buf.rewards[:T, :n] / cfg.reward_scale, cfg.gamma).astype(np.float32)
    return [(torch.from_numpy(buf.obs[:T, j].copy()), torch.from_numpy(buf.actions[:T, j].copy()),
             torch.from_numpy(returns[:, j].copy())) for j in range(n)]


def episode_batch(buf: EpisodeBuffer, cfg):
    """One episode's transitions of all agents as flat tensors: (obs, mask, executed action, return G)
    with G the Monte-Carlo return of reward / reward_scale per agent (bootstrap 0 at the last step)."""
    T, n = buf.steps, buf.n_cav
    obs_rows = buf.obs.shape[2:]
    actions = buf.actions[:T, :n].reshape(T * n)
    mask = buf.mask[:T, :n].reshape(T * n, 5).copy()
    # The executed action is valid under the mask (the supervisor picks among valid actions); should one
    # not be, unmasking it keeps its log-probability finite.  Normally a no-op.
    mask[np.arange(T * n), actions] = True
    returns = discounted_returns(buf.rewards[:T, :n] / cfg.reward_scale, cfg.gamma).reshape(T * n)
    return (torch.from_numpy(buf.obs[:T, :n].reshape(T * n, *obs_rows)), torch.from_numpy(mask),
            torch.from_numpy(actions.copy()), torch.from_numpy(returns.astype(np.float32)))
