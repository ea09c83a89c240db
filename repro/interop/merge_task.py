"""The merge scenario as a BenchMARL task, on our PettingZoo ParallelEnv (``repro.envs.parallel_env``).

BenchMARL's way to bring a custom task (its docs, "Creating a new task"; BenchMARL #145, #236) is a
:class:`benchmarl.environments.TaskClass` whose ``get_env_fun`` returns a TorchRL env.  Ours wraps the merge
env in TorchRL's ``PettingZooWrapper``; what the library needs besides our ParallelEnv is the adapter
:class:`PaddedMergeEnv`:

- variable agent counts: TorchRL's agent group is fixed, so the library sees every one of the density's
  ``possible_agents``.  BenchMARL's losses take no agent mask, so the CAVs absent from an episode are padded
  the "black death" way (as SMAC-style benchmarks treat dead agents): a zero observation, the team's
  (global) reward, done when the episode ends, their actions dropped.  With the global reward every padded
  slot then has the present CAVs' reward, value target and done, so the shared critic is not pulled toward
  zero by empty slots; only the actor sees their zero observations.  ``use_mask=True`` still marks the
  episode's CAVs (``(group, "mask")``, TorchRL's convention; no loss of BenchMARL reads it), and
  ``done_on_any=False``: the episode ends when every agent is done (all CAVs end together);
- no action masking (DECISIONS.md §5): the infos the library sees are empty, so TorchRL finds no
  ``action_mask``; the observation is the (N, 5) view flattened to N x 5 (BenchMARL's MLP takes feature
  vectors), the state ``MergeParallelEnv.state()`` flattened (MAPPO's centralised critic takes it);
- seeding, our way (DECISIONS.md §1): BenchMARL hands the same experiment seed to every env it builds, so the
  adapter ignores it and resets episode k of the i-th env built by one ``get_env_fun`` with
  ``SeedSequence([seed, i, k])``;
- every finished episode's metrics (the definitions of ``repro.algos.evaluate.run_episode``) go to the task's
  ``episodes`` list, in the order they finish: the run's training log.
"""

from __future__ import annotations

import itertools
import pickle

import numpy as np
import torch
from benchmarl.environments.common import TaskClass
from benchmarl.experiment.callback import Callback
from gymnasium import spaces
from pettingzoo import ParallelEnv
from torchrl.data import Composite
from torchrl.envs import EnvBase, PettingZooWrapper

from repro.scenario import NAME, POLICY_STEPS


class PaddedMergeEnv(ParallelEnv):
    """Our ParallelEnv ``env`` (a ``MergeParallelEnv``) with every possible agent present for TorchRL (see the
    module doc: ``agents`` are the episode's CAVs, every other output covers ``possible_agents``); episode k
    resets with ``SeedSequence([*entropy, k])``, finished episodes' metrics go to ``on_episode(row)``."""

    metadata = {"name": "repro_merge_padded_v0", "is_parallelizable": True}

    def __init__(self, env, entropy: tuple[int, ...], on_episode=None):
        self.env = env
        self.entropy = tuple(int(e) for e in entropy)
        self.on_episode = on_episode
        self.possible_agents = list(env.possible_agents)
        self.agents: list[str] = []
        n_obs = int(np.prod(env.observation_space(self.possible_agents[0]).shape))
        self._obs_space = spaces.Box(-np.inf, np.inf, (n_obs,), np.float32)
        self.state_space = spaces.Box(-np.inf, np.inf, (int(np.prod(env.state_space.shape)),), np.float32)
        self._episodes = 0

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self.env.action_space(agent)

    def reset(self, seed=None, options=None):
        # the library's seed is the same for every env it builds: ours derives from (seed, env index, episode)
        obs, _ = self.env.reset(seed=np.random.SeedSequence([*self.entropy, self._episodes]), options=options)
        self._episodes += 1
        self.agents = list(self.env.agents)
        self._steps, self._return, self._speed = 0, 0.0, 0.0
        zero = np.zeros(self._obs_space.shape, np.float32)
        padded = {a: obs[a].reshape(-1) if a in obs else zero for a in self.possible_agents}
        return padded, {a: {} for a in self.possible_agents}

    def step(self, actions):
        obs, rewards, terminations, truncations, infos = self.env.step(
            {a: int(actions[a]) for a in self.agents})
        first = infos[self.agents[0]]
        self._steps += 1
        self._return += first["global_reward"]
        self._speed += float(np.mean([infos[a]["speed"] for a in self.agents]))
        if not self.env.agents:  # the episode ended for every CAV
            self._finish(infos)
        present, self.agents = self.agents, list(self.env.agents)
        zero = np.zeros(self._obs_space.shape, np.float32)
        everyone = self.possible_agents
        return ({a: obs[a].reshape(-1) if a in obs else zero for a in everyone},
                {a: rewards.get(a, first["global_reward"]) for a in everyone},
                dict.fromkeys(everyone, terminations[present[0]]), dict.fromkeys(everyone, truncations[present[0]]),
                {a: {} for a in everyone})

    def _finish(self, infos: dict) -> None:
        if self.on_episode is None:
            return
        ramp = [a for a in infos if infos[a]["ramp_cav"]]
        self.on_episode({"n_cav": len(infos), "steps": self._steps, "return": float(self._return),
                         "avg_speed": self._speed / self._steps,
                         "crashed": any(infos[a]["crashed"] for a in infos),
                         "merged": all(infos[a]["on_main_road"] for a in ramp), "interventions": 0})

    def state(self) -> np.ndarray:
        return self.env.state().reshape(-1)

    # what changes while the env runs (the simulator mid-episode, the episode counter and the running episode's
    # sums), for an exact checkpoint between two batches; the entropy and the sink stay the built env's
    _RUNNING = ("env", "agents", "_episodes", "_steps", "_return", "_speed")

    def snapshot(self) -> bytes:
        """This env's running state (a pickle: the simulator's arrays and generators)."""
        return pickle.dumps({k: getattr(self, k) for k in self._RUNNING if hasattr(self, k)})

    def restore(self, snapshot: bytes) -> None:
        """Continue from a :meth:`snapshot` (of an env built with the same arguments)."""
        self.env.close()
        for k, v in pickle.loads(snapshot).items():  # noqa: S301 - the run's own checkpoint
            setattr(self, k, v)

    def close(self) -> None:
        self.env.close()


class PaddedMergeWrapper(PettingZooWrapper):
    """TorchRL's ``PettingZooWrapper`` of a :class:`PaddedMergeEnv` (``categorical_actions``, ``use_mask``,
    ``done_on_any=False``, ``return_state``), stepping it without the wrapper's per-agent loop.

    The general wrapper copies every agent's entries into its output one at a time through spec lookups (most
    of a training's collection time; our env's own step is a tenth of it).  A padded env always returns every
    possible agent, so each entry is one array; the output is the general wrapper's, entry for entry
    (``tests/interop/test_merge_task.py`` steps both through whole episodes and compares them)."""

    def __init__(self, env: PaddedMergeEnv, device=None):
        super().__init__(env, categorical_actions=True, use_mask=True, done_on_any=False, return_state=True,
                         device=device)
        (self._group, agents), = self.group_map.items()
        if list(agents) != list(env.possible_agents):
            raise ValueError(f"one group of the possible agents in order expected, got {self.group_map}")

    def _mask(self) -> torch.Tensor:
        live = set(self._env.agents)
        return torch.tensor([a in live for a in self._env.possible_agents])

    def _observations(self, obs: dict) -> torch.Tensor:
        return torch.from_numpy(np.stack([obs[a] for a in self._env.possible_agents]).astype(np.float32, copy=False))

    def _reset(self, tensordict=None, **kwargs):
        if tensordict is not None:
            _reset = tensordict.get("_reset", None)
            if _reset is not None and not _reset.all():
                raise RuntimeError(f"a partial reset of {type(self).__name__}: {_reset}")
        obs, _ = self._env.reset(**kwargs)
        out = self.cached_reset_output_zero.clone()
        g = self._group
        out.set((g, "mask"), self._mask())
        out.set((g, "observation"), self._observations(obs))
        out.set("state", torch.from_numpy(np.asarray(self._env.state())))
        return out

    def _step(self, tensordict):
        g, everyone = self._group, self._env.possible_agents
        actions = tensordict.get((g, "action")).numpy()
        obs, rewards, terminations, truncations, _ = self._env.step(dict(zip(everyone, actions, strict=True)))
        terminated = torch.tensor([[bool(terminations[a])] for a in everyone])
        truncated = torch.tensor([[bool(truncations[a])] for a in everyone])
        out = self.cached_step_output_zero.clone()
        out.set((g, "mask"), self._mask())
        out.set((g, "observation"), self._observations(obs))
        out.set((g, "reward"), torch.tensor([[rewards[a]] for a in everyone], dtype=torch.float32))
        out.set((g, "done"), terminated | truncated)
        out.set((g, "terminated"), terminated)
        out.set((g, "truncated"), truncated)
        # done_on_any=False: the episode is done when every agent is
        out.set("done", (terminated | truncated).all().reshape(1))
        out.set("terminated", terminated.all().reshape(1))
        out.set("truncated", truncated.all().reshape(1))
        out.set("state", torch.from_numpy(np.asarray(self._env.state())))
        return out


class MergeTask(TaskClass):
    """The merge task for BenchMARL: ``MergeTask(name, config)`` with ``config`` = the fields of a
    :class:`repro.task.Task` (mode, lanes, reward, w_c, w_l, backend, tn, supervisor_mode; any left out: the task's
    default) and seed (tn None: no safety supervisor; seed: the base of the episodes' seeds).  ``episodes``
    collects the finished training episodes' metrics of the envs it built (the collector's; rows in the
    order they finish)."""

    def __init__(self, name: str, config: dict):
        super().__init__(name, config)
        self.episodes: list[dict] = []

    def make_parallel_env(self, index: int, record: bool) -> PaddedMergeEnv:
        from repro.envs import parallel_env

        cfg = dict(self.config)
        seed = cfg.pop("seed", 0)
        env = parallel_env(**cfg)
        return PaddedMergeEnv(env, (seed, index), self.episodes.append if record else None)

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None, device):
        # one counter per call: BenchMARL calls it once for its test env and once for the collector's envs
        # (SerialEnv builds num_envs of them); only the latter's episodes are the training log
        counter, record = itertools.count(), bool(getattr(self, "_built", False))
        self._built = True

        def make() -> EnvBase:
            return PaddedMergeWrapper(self.make_parallel_env(next(counter), record), device=device)

        return make

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return POLICY_STEPS

    def group_map(self, env: EnvBase) -> dict:
        return env.group_map

    def observation_spec(self, env: EnvBase) -> Composite:
        return _group_keys(env, {"observation"})

    def info_spec(self, env: EnvBase):
        return None

    def state_spec(self, env: EnvBase) -> Composite:
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_mask_spec(self, env: EnvBase):
        return None  # no masking (DECISIONS.md §5): the benchmarks' policies choose among all 5 actions

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    @staticmethod
    def env_name() -> str:
        return NAME


class ForwardingCallback(Callback):
    """A BenchMARL callback handing the collected batches and the updates' losses to ``target``
    (``target.batch_collected(experiment, batch)``, ``target.train_end(training_td)``).  BenchMARL pickles its
    callbacks with the experiment's config: the target (open envs, a progress bar) is left out."""

    def __init__(self, target):
        super().__init__()
        self.target = target

    def on_batch_collected(self, batch):
        self.target.batch_collected(self.experiment, batch)

    def on_train_end(self, training_td, group: str):
        self.target.train_end(training_td)

    def __getstate__(self):
        return {}


def _group_keys(env: EnvBase, keep: set) -> Composite:
    """The env's observation spec with only the ``keep`` entries of each agent group (no state)."""
    spec = env.observation_spec.clone()
    for group in env.group_map:
        for key in list(spec[group].keys()):
            if key not in keep:
                del spec[group][key]
    del spec["state"]
    return spec


def global_rngs() -> dict:
    """The global RNG states BenchMARL draws from (Python, NumPy, torch), as plain values for a checkpoint."""
    import random

    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    return {"python": random.getstate(), "numpy": (kind, torch.from_numpy(keys.copy()), pos, has_gauss, gauss),
            "torch": torch.get_rng_state()}


def set_global_rngs(states: dict) -> None:
    """Set the global RNGs to :func:`global_rngs`' ``states``."""
    import random

    kind, keys, pos, has_gauss, gauss = states["numpy"]
    random.setstate(states["python"])
    np.random.set_state((kind, keys.numpy(), pos, has_gauss, gauss))
    torch.set_rng_state(states["torch"])


def global_rng_saved():
    """A context that restores the global RNGs (Python, NumPy, torch) afterwards: BenchMARL seeds and draws
    from them (``seed_everything``); our code never does, and the caller's state stays as it was."""
    from benchmarl.utils import local_seed

    return local_seed()

