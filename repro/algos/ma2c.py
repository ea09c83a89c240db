"""MA2C, the paper's baseline ("bs"): one actor-critic shared by every CAV, with invalid-action masking.

CleanRL-style, top to bottom: config -> network -> sampling -> loss -> training loop.  The recipe is
DECISIONS.md §3 (paper §III-B/C, Fig. 4, Algorithm 2):

- network: presence (5) -> 32, positions (10) -> 64, speeds (10) -> 64, ReLU each, concat (160) -> 128
  ReLU -> actor logits (5) and critic V(s) (1); invalid actions' logits set to -1e8 before the softmax
  (sized from the observation: N = 8 vehicles with two through lanes gives 8 -> 32, 16 -> 64, 16 -> 64);
- loss: -log pi(a|s) * (G - V) (advantage detached) - 0.01 * entropy + 1.0 * MSE(V, G), with G the
  Monte-Carlo return of reward / 20 per agent over the episode (time limit terminal, bootstrap 0);
- RMSprop (lr 5e-4, alpha 0.99, eps 1e-5), gradient-norm clip 5, ONE update per training episode over
  all agents' transitions; the buffer stores the EXECUTED action (the supervisor's where it replaced one).

Randomness (DECISIONS.md §1): no global RNG.  Training episode k resets the env with
``SeedSequence([seed, k])``; the policy samples from its own ``torch.Generator`` (streams derived from the
run seed: init, training, evaluation at each training episode, test); evaluation never touches the
training stream, so runs are bit-identical (on one machine and BLAS), also across an interruption
and resume.

Acting is a NumPy forward (weights copied once per update; the three encoders fused into one block
matrix; BLAS matmuls plus one numba kernel for head, mask, softmax and sampling) driven by uniforms from
the torch generator; the update is one vectorised torch pass per episode.

The benchmarks (``maa2c``, ``mappo``, ``maacktr``) reuse this file's pieces: ``_linear``,
:class:`NumpyMLPPolicy`, :func:`discounted_returns`, :func:`a2c_loss` and the training loop
:func:`train_run` (checkpoint/resume, evaluation, run directory), which takes the algorithm as a learner.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import torch
from numba import njit
from torch import nn

from repro import runs
from repro.algos.config import TrainConfig, env_config, run_lanes
from repro.algos.evaluate import (
    STREAM_EVAL,
    STREAM_INIT,
    STREAM_TRAIN,
    EpisodeBuffer,
    eval_schedule,
    evaluate_policy,
    obs_shape,
    policy_generator,
    run_episode,
)
from repro.scenario import MAX_CAV_BY_LANES

MASKED_LOGIT = -1e8


# --- 1. config: repro.algos.config.TrainConfig (torch-free, so the CLI imports it cheaply) ----------


# --- 2. network (paper Fig. 4) ------------------------------------------------------------------------
def _linear(n_in: int, n_out: int, generator: torch.Generator) -> nn.Linear:
    """nn.Linear with PyTorch's default init U(+-1/sqrt(fan_in)), drawn from ``generator``."""
    layer = torch.nn.utils.skip_init(nn.Linear, n_in, n_out)  # no draw from the global RNG
    bound = 1.0 / np.sqrt(n_in)
    with torch.no_grad():
        layer.weight.uniform_(-bound, bound, generator=generator)
        layer.bias.uniform_(-bound, bound, generator=generator)
    return layer


class ActorCritic(nn.Module):
    """State-split shared actor-critic. Input: observations (B, N, 5) rows [presence, x, y, vx, vy] of
    N = ``n_obs`` vehicles (5; 8 with two through lanes)."""

    def __init__(self, generator: torch.Generator | None = None, n_obs: int = 5):
        super().__init__()
        g = generator if generator is not None else torch.Generator().manual_seed(0)
        self.n_obs = n_obs
        self.presence = _linear(n_obs, 32, g)
        self.positions = _linear(2 * n_obs, 64, g)
        self.speeds = _linear(2 * n_obs, 64, g)
        self.trunk = _linear(160, 128, g)
        self.actor = _linear(128, 5, g)
        self.critic = _linear(128, 1, g)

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
class NumpyMLPPolicy:
    """The actor of a two-hidden-layer MLP on NumPy arrays: logits = relu(relu(x w1 + b1) w2 + b2) w3 + b3.

    A subclass's ``sync(net)`` copies a torch network's weights into ``w1, b1, w2, b2, w3, b3``.  The two
    big layers are BLAS matmuls and the rest (bias, ReLU, actor head, mask, softmax, sampling) is one
    compiled kernel.  ``act`` samples by inverting the masked softmax's CDF at the given uniforms: a
    masked action has probability exactly 0 and is never returned.
    """

    def __init__(self, net):
        self.sync(net)

    def sync(self, net) -> None:
        raise NotImplementedError

    def _sample(self, obs: np.ndarray, mask: np.ndarray, u: np.ndarray):
        n = obs.shape[0]
        h = obs.reshape(n, self.w1.shape[0]) @ self.w1
        _bias_relu(h, self.b1)
        h = h @ self.w2
        logits = np.empty((n, self.w3.shape[1]), np.float64)
        actions = np.empty(n, np.int64)
        _head_sample(h, self.b2, self.w3, self.b3, mask, u, logits, actions)
        return logits, actions

    def logits(self, obs: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """Actor logits (n, 5), masked ones set to -1e8."""
        if mask is None:
            mask = np.ones((obs.shape[0], self.w3.shape[1]), bool)
        return self._sample(obs, mask, np.zeros(obs.shape[0]))[0]

    def act(self, obs: np.ndarray, mask: np.ndarray, u: np.ndarray) -> np.ndarray:
        """One action per agent, sampled from the masked softmax with uniforms ``u`` in [0, 1)."""
        return self._sample(obs, mask, u)[1]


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


@njit(cache=True)
def _bias_relu(h, b):
    for i in range(h.shape[0]):
        for j in range(h.shape[1]):
            v = h[i, j] + b[j]
            h[i, j] = v if v > 0.0 else 0.0


@njit(cache=True)
def _head_sample(h, b2, w3, b3, mask, u, logits, actions):
    """logits = relu(h + b2) @ w3 + b3, masked to -1e8; actions = inverse CDF of softmax(logits) at u."""
    n, m = h.shape
    k = w3.shape[1]
    p = np.empty(k)
    for i in range(n):
        for a in range(k):
            logits[i, a] = b3[a]
        for j in range(m):
            v = h[i, j] + b2[j]
            if v > 0.0:
                for a in range(k):
                    logits[i, a] += v * w3[j, a]
        top = MASKED_LOGIT
        for a in range(k):
            if not mask[i, a]:
                logits[i, a] = MASKED_LOGIT
            top = max(top, logits[i, a])
        total = 0.0
        for a in range(k):
            p[a] = math.exp(logits[i, a] - top)  # exactly 0 for a masked action (unless all are masked)
            total += p[a]
        threshold = u[i] * total
        cdf = 0.0
        chosen = -1
        for a in range(k):
            if p[a] > 0.0:
                cdf += p[a]
                chosen = a
                if cdf > threshold:
                    break
        actions[i] = chosen


def load_policy(model_path) -> NumpyPolicy:
    state = torch.load(model_path, weights_only=True)
    net = ActorCritic(n_obs=int(state["presence.weight"].shape[1]))  # sized from the saved observation
    net.load_state_dict(state)
    return NumpyPolicy(net)


# --- 4. loss ------------------------------------------------------------------------------------------
def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Monte-Carlo returns G_t = r_t + gamma G_{t+1} along axis 0 (time), bootstrap 0 at the end."""
    r = np.asarray(rewards, dtype=np.float64)
    out = np.empty_like(r)
    acc = np.zeros(r.shape[1:], np.float64)
    for t in range(r.shape[0] - 1, -1, -1):
        acc = r[t] + gamma * acc
        out[t] = acc
    return out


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


def episode_batch(buf: EpisodeBuffer, cfg: TrainConfig):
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


def update(net: nn.Module, optimizer: torch.optim.Optimizer, buf: EpisodeBuffer, cfg, masked: bool = True):
    """One gradient step on one episode's transitions of all agents; returns (loss, entropy).
    ``masked=False`` (MAA2C): the policy is the softmax over all 5 actions."""
    obs, mask, actions, returns = episode_batch(buf, cfg)
    logits, values = net(obs, mask) if masked else net(obs)
    loss, pieces = a2c_loss(logits, values, actions, returns, cfg.entropy_coef, cfg.value_coef)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
    optimizer.step()
    return float(loss.detach()), float(pieces["entropy"])


# --- 5. training loop ---------------------------------------------------------------------------------
class MA2C:
    """MA2C's learner for :func:`train_run`: the network, its RMSprop, and the NumPy policy acting with it.
    MAA2C subclasses it with another network and policy class and ``masked = False``."""

    network_class = ActorCritic
    policy_class = NumpyPolicy
    masked = True

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self.net = init_network(cfg, self.network_class)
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


def make_train_env(cfg):
    """The run's environment (:func:`repro.algos.config.env_config`: lanes, reward, supervisor and its mode)."""
    from repro.envs import make_env

    return make_env(cfg.mode, backend=cfg.backend, **env_config(cfg))


def init_network(cfg, network_class: type[nn.Module] = ActorCritic) -> nn.Module:
    """The network a run starts from: fresh (init stream of the run seed) or the curriculum parent's
    final weights (``init_from``; the parent must be a finished run)."""
    g, lanes = policy_generator(cfg.seed, STREAM_INIT), run_lanes(cfg)
    # only MA2C's network takes n_obs: the benchmarks' configs have one through lane (no lanes field)
    net = network_class(g, n_obs=obs_shape(lanes)[0]) if lanes != 1 else network_class(g)
    if cfg.init_from is not None:
        net.load_state_dict(parent_weights(cfg))
    return net


def parent_weights(cfg) -> dict:
    """The final weights (model.pt) of the curriculum parent ``cfg.init_from``, a finished run of the same
    algorithm family (MA2C for ma2c, else the algorithm itself)."""
    parent = _check_parent(cfg)
    return runs.torch_load(parent / runs.MODEL, f"restore it or train the parent run {parent.name} again")


def _check_parent(cfg) -> Path:
    parent = Path(cfg.init_from)
    if not parent.is_dir():
        raise ValueError(f"init_from {cfg.init_from}: no such run directory")
    if not runs.is_trained(parent):
        raise ValueError(f"init_from {cfg.init_from}: not a complete run (training unfinished or no model.pt)")
    parent_cfg = runs.read_manifest(parent).get("config", {})
    if parent_cfg.get("lanes", 1) != getattr(cfg, "lanes", 1):
        raise ValueError(f"init_from {cfg.init_from}: parent has {parent_cfg.get('lanes', 1)} through lane(s), "
                         f"this run {cfg.lanes}")
    algo = parent_cfg.get("algo")
    if algo != cfg.algo:
        weights = "MA2C" if cfg.algo == "ma2c" else cfg.algo
        raise ValueError(f"init_from {cfg.init_from}: parent algo {algo!r} has no {weights} weights")
    return parent


def train(cfg: TrainConfig, run_dir, progress: bool = True, stop_after: int | None = None) -> Path:
    """Train MA2C ``cfg`` into ``run_dir`` (see :func:`train_run`)."""
    return train_run(cfg, run_dir, MA2C, progress, stop_after)


def train_run(cfg, run_dir, learner_cls, progress: bool = True, stop_after: int | None = None) -> Path:
    """Train ``cfg`` into ``run_dir`` (resuming from its checkpoint.pt; a trained run is skipped).

    ``learner_cls(cfg)`` builds the algorithm (the curriculum parent's weights included): ``.policy`` acts
    (``act(obs, mask, uniforms)``), ``.update(buffer) -> (loss, entropy)`` learns from one episode and
    re-syncs the policy, ``.state_dict()`` / ``.load_state_dict()`` are its checkpoint entries, whose
    ``"model"`` entry is the final model.pt.
    ``stop_after``: return, as if interrupted, once that many episodes are done (for tests).
    """
    run_dir = Path(run_dir)
    runs.read_own_manifest(run_dir, cfg)
    if runs.is_trained(run_dir):
        return run_dir
    if cfg.init_from is not None:
        _check_parent(cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    with runs.training_lock(run_dir):
        manifest = runs.read_own_manifest(run_dir, cfg)  # again under the lock: another process may have trained
        if runs.is_trained(run_dir):
            return run_dir
        fresh = manifest is None
        if fresh:
            manifest = runs.new_manifest(cfg)  # with the first segment's provenance
            runs.atomic_write_json(run_dir / runs.MANIFEST, manifest)

        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            return _train(cfg, run_dir, manifest, learner_cls, progress, stop_after, fresh)
        finally:
            torch.set_num_threads(threads)


def _train(cfg, run_dir, manifest, learner_cls, progress, stop_after, fresh=True) -> Path:
    learner = learner_cls(cfg)
    generator = policy_generator(cfg.seed, STREAM_TRAIN)
    train_rows = {c: [] for c in runs.TRAIN_COLUMNS}
    eval_rows = {c: [] for c in runs.EVAL_COLUMNS}
    clock = {"train": runs.WallClock(), "evals": runs.WallClock()}  # timing.json's, kept apart from the rows
    done, steps_done, wall = 0, 0, 0.0

    ckpt_path = run_dir / runs.CHECKPOINT
    if ckpt_path.is_file():
        ckpt = runs.torch_load(ckpt_path, "delete it to restart the run from episode 0")
        learner.load_state_dict(ckpt)
        generator.set_state(ckpt["generator"])
        train_rows, eval_rows = ckpt["train_rows"], ckpt["eval_rows"]
        clock = runs.WallClock.restore(ckpt.get("wall_clock"), train=train_rows, evals=eval_rows)
        done, steps_done, wall = ckpt["episodes_done"], ckpt["steps_done"], ckpt["wall_time_s"]
    if not fresh:  # a resume (or a restart before the first checkpoint): record the code that goes on
        runs.atomic_write_json(run_dir / runs.MANIFEST, runs.begin_segment(manifest, done))
        if progress:
            _say(f"resuming {run_dir} from episode {done} ({'checkpoint.pt' if done else 'no checkpoint yet'})")

    env, eval_env = make_train_env(cfg), make_train_env(cfg)
    lanes = run_lanes(cfg)
    # a learner with a centralised critic (standard MAPPO) asks for the scene's global state too
    buf = EpisodeBuffer(MAX_CAV_BY_LANES[lanes][cfg.mode], obs=obs_shape(lanes),
                        scene_rows=getattr(learner, "scene_rows", 0))
    schedule = eval_schedule(cfg.mode, cfg.eval_episodes, lanes)
    stored_action = getattr(cfg, "stored_action", "executed")  # the benchmarks: no supervisor, both agree

    def save(final: bool) -> None:
        state = learner.state_dict()
        runs.atomic_torch_save(ckpt_path, {
            **state, "generator": generator.get_state(),
            "episodes_done": done, "steps_done": steps_done, "wall_time_s": wall,
            "train_rows": train_rows, "eval_rows": eval_rows, "config_hash": runs.config_hash(cfg),
            "wall_clock": {k: c.state() for k, c in clock.items()}})
        runs.atomic_write_csv(run_dir / runs.EVALS_CSV, eval_rows, runs.EVAL_COLUMNS)
        if final:  # the training log only at the end: rewriting 20k rows every checkpoint costs ~10 %
            runs.atomic_write_csv(run_dir / runs.TRAIN_CSV, train_rows, runs.TRAIN_COLUMNS,
                                  runs.TRAIN_FLOAT_FORMAT)
            runs.atomic_torch_save(run_dir / runs.MODEL, state["model"])
            runs.update_timing(run_dir, **{k: c.means() for k, c in clock.items()})
        manifest.update(episodes_done=done, wall_time_s=round(wall, 3),
                        steps_per_s=round(steps_done / wall, 1) if wall > 0 else None)
        if final:
            manifest.update(status=runs.RunStatus.COMPLETE, finished=runs.utc_now())
        runs.atomic_write_json(run_dir / runs.MANIFEST, manifest)

    last_eval = float(np.mean(eval_rows["return"][-cfg.eval_episodes:])) if eval_rows["return"] else None
    with _TrainProgress(progress, runs.run_name(cfg), cfg.episodes, done) as bar:
        t0 = time.perf_counter()
        while done < cfg.episodes:
            # rollout of training episode `done`, then the update on its transitions
            row = run_episode(env, learner.policy, generator, np.random.SeedSequence([cfg.seed, done]), buffer=buf,
                              stored_action=stored_action)
            loss, entropy = learner.update(buf)
            row = {"episode": done, **row, "loss": loss, "entropy": entropy}
            for c in runs.TRAIN_COLUMNS:
                train_rows[c].append(row[c])
            clock["train"].add(row)
            done += 1
            steps_done += row["steps"]

            if done % cfg.eval_every == 0:
                eval_gen = policy_generator(cfg.seed, STREAM_EVAL, done)  # never the training stream
                ev = evaluate_policy(eval_env, learner.policy, eval_gen, schedule)
                for i, r in enumerate(ev):
                    r = {"train_episode": done, "eval_index": i, **r}
                    for c in runs.EVAL_COLUMNS:
                        eval_rows[c].append(r[c])
                    clock["evals"].add(r)
                last_eval = float(np.mean([r["return"] for r in ev]))
                now = time.perf_counter()
                wall, t0 = wall + now - t0, now
                save(final=False)
            bar.update(done, steps_done, wall + time.perf_counter() - t0, last_eval)
            if stop_after is not None and done >= stop_after and done < cfg.episodes:
                return run_dir
        wall += time.perf_counter() - t0
    save(final=True)
    env.close()
    eval_env.close()
    return run_dir


def _say(text: str) -> None:
    from rich.console import Console

    Console(stderr=True).print(text, highlight=False, markup=False, soft_wrap=True)


class _TrainProgress:
    """Rich progress bar: episodes, steps/s, last evaluation return, ETA (no-op when disabled)."""

    def __init__(self, enabled: bool, name: str, total: int, done: int):
        self.enabled, self.name, self.total, self.done = enabled, name, total, done
        self._last = 0.0

    def __enter__(self):
        if self.enabled:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TextColumn("{task.fields[sps]} steps/s"),
                                TextColumn("eval {task.fields[ev]}"),
                                TimeRemainingColumn())
            self.bar.__enter__()
            self.task = self.bar.add_task(self.name, total=self.total, completed=self.done, sps="-", ev="-")
        return self

    def update(self, done: int, steps: int, wall: float, last_eval: float | None) -> None:
        if not self.enabled or (wall - self._last < 0.2 and done < self.total):
            return
        self._last = wall
        self.bar.update(self.task, completed=done, sps=f"{steps / wall:,.0f}" if wall > 0 else "-",
                        ev="-" if last_eval is None else f"{last_eval:.1f}")

    def __exit__(self, *exc):
        if self.enabled:
            self.bar.__exit__(*exc)
        return False
