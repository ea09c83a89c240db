"""MAPPO, the paper's MARL benchmark, in two variants (``MAPPOConfig.variant``; DECISIONS.md §5, revised).

CleanRL-style, top to bottom: config -> networks -> acting -> losses -> update (learner).

``standard`` (the default): MAPPO as in Yu et al. 2022, "The Surprising Effectiveness of PPO in Cooperative
Multi-Agent Games", with their recommended settings (every value in docs/deviations.md):

- actor shared by every CAV on its own observation (MAA2C's plain 25 -> 128 -> 128 -> 5, softmax over all 5
  actions); a centralised critic V (128 -> 128 -> 1) on the agent-specific global state: the ego's
  observation (25), every vehicle of the scene (``MergeEnv.scene_state``: [presence, is_cav, x, y, vx, vy],
  padded to the density's largest vehicle count) and the time step t / 100 (the time limit is terminal);
- an on-policy batch of ``batch_episodes`` (10) episodes, then ``epochs`` (15) full-batch steps (no
  mini-batches) of the actor (clipped ratio 0.2, entropy 0.01, advantages normalised over the batch) and
  the critic (Huber loss, delta 10, on returns normalised by a running ValueNorm, clipped against the old
  V by 0.2), each with its own Adam (lr 5e-4, eps 1e-5) and gradient-norm clip 10;
- GAE (gamma 0.99, lambda 0.95) per agent on reward / 20, V = 0 after the last step (time limit terminal).

``coded``: as the authors' public code does it (reference-code.md §7.3): :mod:`repro.algos.mappo_coded`, whose
actor and clipped surrogate loss this variant shares.

Both: the global reward, no supervisor (DECISIONS.md §5).  The rollout stores the sampled (proposed) action;
without a supervisor it is the executed one.  The training loop, run directory, evaluation and determinism
are :mod:`repro.algos.trainer`'s; the returns, GAE and ValueNorm :mod:`repro.algos.returns`'.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import torch
from torch import nn

from repro.algos import trainer
from repro.algos.config import MAPPOConfig as TrainConfig
from repro.algos.evaluate import EpisodeBuffer
from repro.algos.losses import ppo_clip_loss
from repro.algos.maa2c import NumpyPolicy
from repro.algos.mappo_coded import MAPPO, OBS_DIM, Actor
from repro.algos.nets import clipped_step, entropy, linear, log_prob
from repro.algos.returns import ValueNorm, gae
from repro.scenario import MAX_VEHICLES_BY_LANES, POLICY_STEPS, SCENE_FEATURES

__all__ = ["LEARNERS", "StandardMAPPO", "StandardMAPPONet", "TrainConfig", "VCritic", "load_policy", "train"]


# --- 1. config: repro.algos.config.MAPPOConfig (torch-free) -------------------------------------------
# --- 2. networks: the coded variant's actor (repro.algos.mappo_coded.Actor), a centralised V --------------------
def state_dim(scene_rows: int) -> int:
    """Width of the standard critic's input: ego observation, scene rows, time step."""
    return OBS_DIM + scene_rows * SCENE_FEATURES + 1


class VCritic(nn.Module):
    """Standard: centralised V on the agent-specific global state, ``state_dim`` -> 128 -> 128 -> 1."""

    def __init__(self, n_in: int, generator: torch.Generator):
        super().__init__()
        self.fc1 = linear(n_in, 128, generator)
        self.fc2 = linear(128, 128, generator)
        self.value = linear(128, 1, generator)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        """V (B,) of states (B, state_dim), in ValueNorm's normalised units."""
        return self.value(torch.relu(self.fc2(torch.relu(self.fc1(state))))).squeeze(-1)


class StandardMAPPONet(nn.Module):
    """Standard: the shared actor and the centralised V (initialised in that order); its state_dict is model.pt."""

    def __init__(self, generator: torch.Generator | None = None, scene_rows: int = 6):
        super().__init__()
        g = generator if generator is not None else torch.Generator().manual_seed(0)
        self.policy = Actor(g)
        self.v = VCritic(state_dim(scene_rows), g)


# --- 3. acting: MAA2C's unmasked NumPy policy on the actor --------------------------------------------------
def load_policy(model_path) -> NumpyPolicy:
    """The actor of a saved model.pt of either variant (both keep it under ``policy.``)."""
    state = torch.load(model_path, weights_only=True)
    actor = Actor(torch.Generator().manual_seed(0))
    actor.load_state_dict({k.removeprefix("policy."): v for k, v in state.items() if k.startswith("policy.")})
    return NumpyPolicy(actor)


# --- 4. loss: the clipped value loss (the actor's: losses.ppo_clip_loss) and the critic's input -----
def clipped_value_loss(values: torch.Tensor, old_values: torch.Tensor, targets: torch.Tensor, clip: float,
                       huber_delta: float) -> torch.Tensor:
    """mean(max(huber(V - R), huber(V_clipped - R))) with V_clipped = V_old + clip(V - V_old, -clip, clip)."""
    clipped = old_values + torch.clamp(values - old_values, -clip, clip)
    loss = nn.functional.huber_loss(values, targets, reduction="none", delta=huber_delta)
    loss_clipped = nn.functional.huber_loss(clipped, targets, reduction="none", delta=huber_delta)
    return torch.max(loss, loss_clipped).mean()


def critic_states(buf: EpisodeBuffer) -> np.ndarray:
    """Standard: the agent-specific global states (T, n, state_dim) of one episode: agent j's observation, the
    scene before the step, and t / 100."""
    T, n = buf.steps, buf.n_cav
    scene = np.broadcast_to(buf.scenes[:T].reshape(T, 1, -1), (T, n, buf.scenes[0].size))
    t = np.broadcast_to((np.arange(T, dtype=np.float32) / POLICY_STEPS)[:, None, None], (T, n, 1))
    return np.concatenate([buf.obs[:T, :n].reshape(T, n, OBS_DIM), scene, t], axis=2)


# --- 5. update (learner) -------------------------------------------------------------------------------------
EPISODE_KEYS = ("obs", "states", "actions", "rewards")


class StandardMAPPO:
    """Standard: the learner for :func:`repro.algos.trainer.train`.  ``update`` keeps each episode until
    ``batch_episodes`` are in, then learns from the batch (the policy acting meanwhile is the batch's behaviour
    policy); it returns (mean over epochs of actor + critic loss, NaN for an episode that completes no batch;
    entropy of the acting policy on the episode)."""

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        # the trainer records env.scene_state() for it (padded to the density's vehicle count; one through lane)
        self.scene_rows = MAX_VEHICLES_BY_LANES[1][cfg.mode]
        self.net = trainer.init_network(cfg, functools.partial(StandardMAPPONet, scene_rows=self.scene_rows))
        self.actor_optimizer = torch.optim.Adam(self.net.policy.parameters(), lr=cfg.lr, eps=cfg.adam_eps)
        self.critic_optimizer = torch.optim.Adam(self.net.v.parameters(), lr=cfg.critic_lr, eps=cfg.adam_eps)
        self.value_norm = ValueNorm()
        self.pending: list[dict] = []  # the episodes of the batch being collected
        self.updates = 0
        self.policy = NumpyPolicy(self.net.policy)

    def update(self, buf: EpisodeBuffer) -> tuple[float, float]:
        T, n = buf.steps, buf.n_cav
        episode = {"obs": torch.from_numpy(buf.obs[:T, :n].reshape(T, n, OBS_DIM).copy()),
                   "states": torch.from_numpy(critic_states(buf)),
                   "actions": torch.from_numpy(buf.actions[:T, :n].copy()),
                   "rewards": torch.from_numpy(buf.rewards[:T, :n] / self.cfg.reward_scale)}
        with torch.no_grad():
            acting_entropy = float(entropy(self.net.policy(episode["obs"].reshape(T * n, OBS_DIM))))
        self.pending.append(episode)
        if len(self.pending) < self.cfg.batch_episodes:
            return math.nan, acting_entropy
        loss = self._learn(self.pending)
        self.pending = []
        self.updates += 1
        self.policy.sync(self.net.policy)
        return loss, acting_entropy

    def _batch(self, episodes: list[dict]):
        """The batch as flat tensors: obs, states, actions, advantages (normalised), returns (normalised by the
        updated ValueNorm), old log-probabilities and old (normalised) values."""
        cfg, net = self.cfg, self.net
        advantages, returns, old_values = [], [], []
        with torch.no_grad():
            for ep in episodes:
                T, n = ep["actions"].shape
                v = net.v(ep["states"].reshape(T * n, -1))
                old_values.append(v)
                v_real = self.value_norm.denormalize(v.double().numpy().reshape(T, n))
                a = gae(ep["rewards"].numpy(), v_real, cfg.gamma, cfg.gae_lambda)
                advantages.append(a.reshape(-1))
                returns.append((a + v_real).reshape(-1))
        obs, states, actions = (torch.cat([ep[k].reshape(-1, *ep[k].shape[2:]) for ep in episodes])
                                for k in ("obs", "states", "actions"))
        adv, ret = np.concatenate(advantages), np.concatenate(returns)
        self.value_norm.update(ret)
        adv = torch.from_numpy(((adv - adv.mean()) / (adv.std() + 1e-5)).astype(np.float32))
        ret = torch.from_numpy(self.value_norm.normalize(ret).astype(np.float32))
        with torch.no_grad():
            old_logp = log_prob(net.policy(obs), actions)
        return obs, states, actions, adv, ret, old_logp, torch.cat(old_values)

    def _learn(self, episodes: list[dict]) -> float:
        """``epochs`` full-batch steps of the actor (clipped ratio, entropy bonus) and the critic (clipped Huber
        value loss); returns the mean over epochs of actor + critic loss."""
        cfg, net = self.cfg, self.net
        obs, states, actions, adv, ret, old_logp, old_v = self._batch(episodes)
        losses = []
        for _ in range(cfg.epochs):
            logits = net.policy(obs)
            actor_loss = ppo_clip_loss(log_prob(logits, actions), old_logp, adv, cfg.clip_eps) \
                - cfg.entropy_coef * entropy(logits)
            clipped_step(self.actor_optimizer, actor_loss, net.policy, cfg.grad_clip)
            critic_loss = cfg.value_coef * clipped_value_loss(net.v(states), old_v, ret, cfg.value_clip,
                                                              cfg.huber_delta)
            clipped_step(self.critic_optimizer, critic_loss, net.v, cfg.grad_clip)
            losses.append(float(actor_loss.detach()) + float(critic_loss.detach()))
        return float(np.mean(losses))

    def state_dict(self) -> dict:
        return {"model": self.net.state_dict(), "value_norm": self.value_norm.state_dict(),
                "optimizer": {"actor": self.actor_optimizer.state_dict(),
                              "critic": self.critic_optimizer.state_dict()},
                "pending": [[ep[k] for k in EPISODE_KEYS] for ep in self.pending], "updates": self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["model"])
        self.value_norm.load_state_dict(state["value_norm"])
        self.actor_optimizer.load_state_dict(state["optimizer"]["actor"])
        self.critic_optimizer.load_state_dict(state["optimizer"]["critic"])
        self.pending = [dict(zip(EPISODE_KEYS, ep, strict=True)) for ep in state["pending"]]
        self.updates = int(state["updates"])
        self.policy.sync(self.net.policy)


LEARNERS = {"standard": StandardMAPPO, "coded": MAPPO}


def train(cfg: TrainConfig, run_dir, progress: bool = True, stop_after: int | None = None) -> Path:
    """Train MAPPO ``cfg`` (its variant) into ``run_dir`` (see :func:`repro.algos.trainer.train`)."""
    return trainer.train(cfg, run_dir, LEARNERS[cfg.variant], progress, stop_after)
