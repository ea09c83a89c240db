"""MAPPO, the paper's MARL benchmark, in two variants (``MAPPOConfig.variant``; DECISIONS.md §5, revised).

CleanRL-style, top to bottom: config -> networks -> acting -> losses -> updates -> training loop.

``standard`` (the default): MAPPO as in Yu et al. 2022, "The Surprising Effectiveness of PPO in Cooperative
Multi-Agent Games", with their recommended settings (every value in docs/deviations.md):

- actor shared by every CAV on its own observation (MAA2C's plain 25 -> 128 -> 128 -> 5, softmax over all 5
  actions); a centralised critic V on the agent-specific global state: the ego's observation (25), every
  vehicle of the scene (``MergeEnv.scene_state``: [presence, is_cav, x, y, vx, vy], padded to the density's
  largest vehicle count) and the time step t / 100 (the time limit is terminal), 128 -> 128 -> 1;
- an on-policy batch of ``batch_episodes`` (10) episodes, then ``epochs`` (15) full-batch steps (no
  mini-batches) of the actor (clipped ratio 0.2, entropy 0.01, advantages normalised over the batch) and
  the critic (Huber loss, delta 10, on returns normalised by a running ValueNorm, clipped against the old
  V by 0.2), each with its own Adam (lr 5e-4, eps 1e-5) and gradient-norm clip 10;
- GAE (gamma 0.99, lambda 0.95) per agent on reward / 20, V = 0 after the last step (time limit terminal).

``coded``: as the authors' public code does it (reference-code.md §7.3), bit-identical to the runs cached
before the variants existed:

- networks, shared by every CAV: actor 25 -> 128 ReLU -> 128 ReLU -> 5 (softmax over all 5 actions: no
  masking); critic Q(s, a): 25 -> 128 ReLU, concatenated with the one-hot action (133) -> 128 ReLU -> 1;
  an old-policy actor and a target critic, hard-copied from the live ones after every 3rd update;
- per episode, for each agent j in turn (one actor and one critic RMSprop step each, gradient-norm clip 5):
  A = G_j - Q_target(s_j, a_j), ratio = pi(a_j|s_j) / pi_old(a_j|s_j), actor loss
  -mean(min(ratio A, clip(ratio, 0.8, 1.2) A)) (no entropy term, no GAE, no advantage normalisation),
  critic loss MSE(Q(s_j, a_j), G_j), with G the Monte-Carlo return of reward / 20 (time limit terminal);
- RMSprop lr 5e-4 (actor and critic), alpha 0.99, eps 1e-8 (torch's default: the authors do not pass the
  ini's 1e-5).

Both: the global reward, no supervisor (DECISIONS.md §5).  The rollout stores the sampled (proposed) action;
without a supervisor it is the executed one.  The training loop, run directory, evaluation and determinism
are MA2C's (:func:`repro.algos.ma2c.train_run`).
"""

from __future__ import annotations

import copy
import functools
import math
from pathlib import Path

import numpy as np
import torch
from torch import nn

from repro.algos import ma2c
from repro.algos.config import MAPPOConfig as TrainConfig
from repro.algos.evaluate import N_ACTIONS, POLICY_STEPS, SCENE_FEATURES, EpisodeBuffer
from repro.algos.ma2c import _linear, discounted_returns
from repro.algos.maa2c import NumpyPolicy

__all__ = ["Actor", "MAPPONet", "QCritic", "StandardMAPPONet", "TrainConfig", "VCritic", "ValueNorm", "gae",
           "load_policy", "ppo_clip_loss", "train"]

OBS_DIM = 25  # the flattened 5 x 5 observation
VALUE_NORM_BETA = 0.99999  # ValueNorm's decay (Yu et al.'s), with its 1e-5 debiasing floor and 1e-2 variance floor


# --- 1. config: repro.algos.config.MAPPOConfig (torch-free) -------------------------------------------


# --- 2. networks --------------------------------------------------------------------------------------------
class Actor(nn.Module):
    """Policy 25 -> 128 -> 128 -> 5 (layer names as MAA2C's, so its NumPy policy acts with it)."""

    def __init__(self, generator: torch.Generator):
        super().__init__()
        self.fc1 = _linear(OBS_DIM, 128, generator)
        self.fc2 = _linear(128, 128, generator)
        self.actor = _linear(128, N_ACTIONS, generator)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Logits (B, 5) over all 5 actions."""
        return self.actor(torch.relu(self.fc2(torch.relu(self.fc1(obs.reshape(obs.shape[0], OBS_DIM))))))


class QCritic(nn.Module):
    """Coded: Q(s, a), the state through 25 -> 128, then with the one-hot action 133 -> 128 -> 1."""

    def __init__(self, generator: torch.Generator):
        super().__init__()
        self.fc1 = _linear(OBS_DIM, 128, generator)
        self.fc2 = _linear(128 + N_ACTIONS, 128, generator)
        self.value = _linear(128, 1, generator)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q (B,) of the actions (B,) int64."""
        h = torch.relu(self.fc1(obs.reshape(obs.shape[0], OBS_DIM)))
        onehot = nn.functional.one_hot(actions, N_ACTIONS).to(h.dtype)
        return self.value(torch.relu(self.fc2(torch.cat([h, onehot], dim=1)))).squeeze(-1)


class MAPPONet(nn.Module):
    """Coded: actor and Q critic (initialised in that order from one generator); its state_dict is model.pt."""

    def __init__(self, generator: torch.Generator | None = None):
        super().__init__()
        g = generator if generator is not None else torch.Generator().manual_seed(0)
        self.policy = Actor(g)
        self.q = QCritic(g)


def state_dim(scene_rows: int) -> int:
    """Width of the standard critic's input: ego observation, scene rows, time step."""
    return OBS_DIM + scene_rows * SCENE_FEATURES + 1


class VCritic(nn.Module):
    """Standard: centralised V on the agent-specific global state, ``state_dim`` -> 128 -> 128 -> 1."""

    def __init__(self, n_in: int, generator: torch.Generator):
        super().__init__()
        self.fc1 = _linear(n_in, 128, generator)
        self.fc2 = _linear(128, 128, generator)
        self.value = _linear(128, 1, generator)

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


# --- 4. losses ----------------------------------------------------------------------------------------------
def ppo_clip_loss(logp: torch.Tensor, old_logp: torch.Tensor, advantage: torch.Tensor, clip_eps: float):
    """-mean(min(ratio A, clip(ratio, 1 - eps, 1 + eps) A)) with ratio = exp(logp - old_logp)."""
    ratio = torch.exp(logp - old_logp)
    clipped = torch.clamp(ratio, 1.0 - clip_eps, 1.0 + clip_eps)
    return -torch.min(ratio * advantage, clipped * advantage).mean()


def clipped_value_loss(values: torch.Tensor, old_values: torch.Tensor, targets: torch.Tensor, clip: float,
                       huber_delta: float) -> torch.Tensor:
    """mean(max(huber(V - R), huber(V_clipped - R))) with V_clipped = V_old + clip(V - V_old, -clip, clip)."""
    clipped = old_values + torch.clamp(values - old_values, -clip, clip)
    loss = nn.functional.huber_loss(values, targets, reduction="none", delta=huber_delta)
    loss_clipped = nn.functional.huber_loss(clipped, targets, reduction="none", delta=huber_delta)
    return torch.max(loss, loss_clipped).mean()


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
    """Coded: per agent j, (observations (T, 5, 5), actions (T,), returns G (T,)) of one episode, with G the
    Monte-Carlo return of reward / reward_scale (bootstrap 0 at the last step)."""
    T, n = buf.steps, buf.n_cav
    returns = discounted_returns(buf.rewards[:T, :n] / cfg.reward_scale, cfg.gamma).astype(np.float32)
    return [(torch.from_numpy(buf.obs[:T, j].copy()), torch.from_numpy(buf.actions[:T, j].copy()),
             torch.from_numpy(returns[:, j].copy())) for j in range(n)]


def critic_states(buf: EpisodeBuffer) -> np.ndarray:
    """Standard: the agent-specific global states (T, n, state_dim) of one episode: agent j's observation, the
    scene before the step, and t / 100."""
    T, n = buf.steps, buf.n_cav
    scene = np.broadcast_to(buf.scenes[:T].reshape(T, 1, -1), (T, n, buf.scenes[0].size))
    t = np.broadcast_to((np.arange(T, dtype=np.float32) / POLICY_STEPS)[:, None, None], (T, n, 1))
    return np.concatenate([buf.obs[:T, :n].reshape(T, n, OBS_DIM), scene, t], axis=2)


def _log_prob(logits: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    return torch.log_softmax(logits, dim=-1).gather(1, actions[:, None]).squeeze(1)


def _entropy(logits: torch.Tensor) -> torch.Tensor:
    logp = torch.log_softmax(logits, dim=-1)
    return -(logp.exp() * logp).sum(dim=-1).mean()


def _step(optimizer: torch.optim.Optimizer, loss: torch.Tensor, module: nn.Module, grad_clip: float) -> None:
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(module.parameters(), grad_clip)
    optimizer.step()


# --- 5. updates and training loop ---------------------------------------------------------------------------
def _check_parent_variant(cfg: TrainConfig) -> None:
    """A curriculum parent must be of the same variant: the two variants' critics differ."""
    from repro import runs

    if cfg.init_from is None:
        return
    parent = (runs.read_manifest(cfg.init_from) or {}).get("config", {})
    if parent.get("variant", "coded") != cfg.variant:
        raise ValueError(f"init_from {cfg.init_from}: a {parent.get('variant', 'coded')} MAPPO run, this run is "
                         f"{cfg.variant}")


class MAPPO:
    """Coded: the learner for :func:`repro.algos.ma2c.train_run`: live and target networks, two RMSprops."""

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        _check_parent_variant(cfg)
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


EPISODE_KEYS = ("obs", "states", "actions", "rewards")


class StandardMAPPO:
    """Standard: the learner for :func:`repro.algos.ma2c.train_run`.  ``update`` keeps each episode until
    ``batch_episodes`` are in, then learns from the batch (the policy acting meanwhile is the batch's behaviour
    policy); it returns (mean over epochs of actor + critic loss, NaN for an episode that completes no batch;
    entropy of the acting policy on the episode)."""

    def __init__(self, cfg: TrainConfig):
        from repro.sim.scene import MAX_VEHICLES

        self.cfg = cfg
        self.scene_rows = MAX_VEHICLES[cfg.mode]  # ma2c.train_run records env.scene_state() for it
        _check_parent_variant(cfg)
        self.net = ma2c.init_network(cfg, functools.partial(StandardMAPPONet, scene_rows=self.scene_rows))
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
            entropy = float(_entropy(self.net.policy(episode["obs"].reshape(T * n, OBS_DIM))))
        self.pending.append(episode)
        if len(self.pending) < self.cfg.batch_episodes:
            return math.nan, entropy
        loss = self._learn(self.pending)
        self.pending = []
        self.updates += 1
        self.policy.sync(self.net.policy)
        return loss, entropy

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
            old_logp = _log_prob(net.policy(obs), actions)
        return obs, states, actions, adv, ret, old_logp, torch.cat(old_values)

    def _learn(self, episodes: list[dict]) -> float:
        """``epochs`` full-batch steps of the actor (clipped ratio, entropy bonus) and the critic (clipped Huber
        value loss); returns the mean over epochs of actor + critic loss."""
        cfg, net = self.cfg, self.net
        obs, states, actions, adv, ret, old_logp, old_v = self._batch(episodes)
        losses = []
        for _ in range(cfg.epochs):
            logits = net.policy(obs)
            actor_loss = ppo_clip_loss(_log_prob(logits, actions), old_logp, adv, cfg.clip_eps) \
                - cfg.entropy_coef * _entropy(logits)
            _step(self.actor_optimizer, actor_loss, net.policy, cfg.grad_clip)
            critic_loss = cfg.value_coef * clipped_value_loss(net.v(states), old_v, ret, cfg.value_clip,
                                                              cfg.huber_delta)
            _step(self.critic_optimizer, critic_loss, net.v, cfg.grad_clip)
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
    """Train MAPPO ``cfg`` (its variant) into ``run_dir`` (see :func:`repro.algos.ma2c.train_run`)."""
    return ma2c.train_run(cfg, run_dir, LEARNERS[cfg.variant], progress, stop_after)
