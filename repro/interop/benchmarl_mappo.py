"""``repro train --algo benchmarl-mappo``: BenchMARL's MAPPO on the merge task, as a normal run directory.

The library trains with its own loop, loss and default hyperparameters (``BenchMARLMAPPOConfig``, whose
defaults are BenchMARL 1.5.2's yaml files; docs/interop.md): an ``Experiment`` of ``MappoConfig`` (clipped
PPO, GAE, a centralised critic on the global state, parameters shared by the agents) with its ``MlpConfig``
on :class:`repro.interop.merge_task.MergeTask`, the global reward, no masking, no supervisor.  What is ours is
what every run has, so tables and figures read it like any other (DECISIONS.md §2, §5):

- the budget, in the library's frames: ``episodes`` x 100 (``BenchMARLMAPPOConfig.max_frames``);
- ``train.csv.gz``: every training episode the collector finished, in order (our metrics; ``loss`` and
  ``entropy`` on the last episode of each batch: the mean over BenchMARL's minibatch steps on that batch of
  loss_objective + loss_critic + loss_entropy, and of its entropy; NaN on the others);
- ``evals.csv``: our in-training evaluation (the 3 episodes of ``eval_schedule``, our generator streams) of the
  behaviour policy of the batch in which training episode ``eval_every`` x j finished (BenchMARL's own
  evaluation is off; a batch holds tens of episodes, so the policy evaluated at j x 200 is that batch's);
- ``model.pt``: the actor (:mod:`repro.interop.policy`), tested by ``repro eval`` / the sweep with our protocol.

Determinism: BenchMARL seeds and draws from the global RNGs (``seed_everything(seed)``: initialisation,
sampling, minibatch order); train() sets them from the run seed and restores the caller's afterwards, pins
torch to one thread, and the envs seed their episodes from the run seed (merge_task).  Same seed, same
machine: the same files.

Checkpoint (``checkpoint.pt``, after every ``CHECKPOINT_EVERY`` batches, at the end of BenchMARL's iteration):
an interrupted run resumes where it stopped and ends with the files of an uninterrupted one.  BenchMARL's own
``state_dict`` (the losses' networks, the replay buffer with its sampler, the collector's counters) lacks what a
resumed run needs to be the same run; the checkpoint adds the optimisers' states, the global RNG states (which
BenchMARL's ``run`` would otherwise seed again), the collector's carrier (the next observations, the episodes'
reward sums) and trajectory counter, every collector env's running state (mid-episode), and our rows so far.
It is deleted when the run completes.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from repro import runs
from repro.algos.config import BenchMARLMAPPOConfig as TrainConfig
from repro.algos.evaluate import STREAM_EVAL, eval_schedule, evaluate_policy, policy_generator
from repro.envs import make_env
from repro.errors import ReproUsageError
from repro.interop.policy import BenchMARLPolicy, load_policy

__all__ = ["TrainConfig", "benchmarl_configs", "load_policy", "train"]

LIBRARY_PACKAGES = ("benchmarl", "torchrl", "tensordict")


class LibraryMissingError(ReproUsageError):
    """The interop extra is not installed (a one-line error naming the fix)."""


def require_library() -> None:
    """Raise LibraryMissingError unless BenchMARL and TorchRL import."""
    try:
        import benchmarl  # noqa: F401
        import torchrl  # noqa: F401
    except ImportError as e:
        raise LibraryMissingError(f"benchmarl-mappo needs the interop extra ({e.name} is not installed): "
                                  'pip install -e ".[interop]"') from None


def benchmarl_configs(cfg: TrainConfig, save_folder):
    """BenchMARL's experiment, algorithm and model configs: the library's yaml defaults with the run's fields
    (equal to them unless set otherwise), the budget, and its logging, evaluation and checkpoints off."""
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    experiment = ExperimentConfig.get_from_yaml()
    for name, value in {"lr": cfg.lr, "adam_eps": cfg.adam_eps, "gamma": cfg.gamma, "clip_grad_norm": True,
                        "clip_grad_val": cfg.clip_grad_val,
                        "on_policy_collected_frames_per_batch": cfg.frames_per_batch,
                        "on_policy_n_envs_per_worker": cfg.n_envs,
                        "on_policy_n_minibatch_iters": cfg.minibatch_iters,
                        "on_policy_minibatch_size": cfg.minibatch_size,
                        "max_n_frames": cfg.max_frames(), "max_n_iters": None,
                        "sampling_device": "cpu", "train_device": "cpu", "buffer_device": "cpu",
                        "parallel_collection": False, "evaluation": False, "render": False, "loggers": [],
                        "create_json": False, "checkpoint_interval": 0, "checkpoint_at_end": False,
                        "save_folder": str(save_folder)}.items():
        setattr(experiment, name, value)
    algorithm = MappoConfig.get_from_yaml()
    for name in ("clip_epsilon", "entropy_coef", "critic_coef", "lmbda"):
        setattr(algorithm, name, getattr(cfg, name))
    model = MlpConfig.get_from_yaml()
    model.num_cells = [cfg.hidden, cfg.hidden]
    return experiment, algorithm, model


def merge_task(cfg: TrainConfig):
    """The run's merge task (its env is the run's task's: BenchMARL's config is a plain dict of its fields)."""
    import dataclasses

    from repro.interop.merge_task import MergeTask

    return MergeTask(f"merge_{cfg.mode}", {**dataclasses.asdict(cfg.task), "seed": cfg.seed})


def actor_state(experiment) -> dict:
    """The shared actor's weights (the collector's policy) as the state_dict of
    :func:`repro.interop.policy.actor_network`: its ``MultiAgentMLP``'s parameters, one set for every agent
    (``share_policy_params``)."""
    mlp = next(m for m in experiment.policy.modules() if type(m).__name__ == "MultiAgentMLP")
    return {".".join(k): v.detach().clone() for k, v in mlp.params.items(include_nested=True, leaves_only=True)}


class RunLog:
    """The run's rows as BenchMARL trains (through ``merge_task.ForwardingCallback``): turns the task's
    finished episodes into training rows, evaluates at every ``eval_every`` episodes and
    puts each update's loss and entropy on its batch's last episode."""

    def __init__(self, cfg: TrainConfig, task, run_dir: Path, manifest: dict, bar):
        self.cfg, self.task, self.run_dir, self.manifest, self.bar = cfg, task, run_dir, manifest, bar
        self.train_rows = {c: [] for c in runs.TRAIN_COLUMNS}
        self.eval_rows = {c: [] for c in runs.EVAL_COLUMNS}
        self.eval_list: list[dict] = []
        self.eval_env = make_env(cfg.task)
        self.schedule = eval_schedule(cfg.mode, cfg.eval_episodes, cfg.lanes)
        self.frames, self.last_eval, self.wall, self.t0 = 0, None, 0.0, time.perf_counter()

    @property
    def episodes_done(self) -> int:
        return len(self.train_rows["episode"])

    def add_wall(self) -> None:
        """Add the wall time since the last call (or the start) to ``wall``."""
        now = time.perf_counter()
        self.wall, self.t0 = self.wall + now - self.t0, now

    def state(self) -> dict:
        """The checkpoint's rows so far (and the task's finished episodes, which the rows are made of)."""
        return {"episodes_done": self.episodes_done, "frames": self.frames, "wall_time_s": self.wall,
                "train_rows": self.train_rows, "eval_rows": self.eval_rows, "eval_list": self.eval_list,
                "episodes": self.task.episodes, "last_eval": self.last_eval, "config_hash": runs.config_hash(self.cfg)}

    def load_state(self, ckpt: dict) -> None:
        if ckpt.get("config_hash") != runs.config_hash(self.cfg):
            raise ValueError(f"{self.run_dir / runs.CHECKPOINT} is another run's checkpoint")
        self.frames, self.wall, self.last_eval = ckpt["frames"], ckpt["wall_time_s"], ckpt["last_eval"]
        self.train_rows, self.eval_rows, self.eval_list = ckpt["train_rows"], ckpt["eval_rows"], ckpt["eval_list"]
        self.task.episodes[:] = ckpt["episodes"]

    def batch_collected(self, experiment, batch) -> None:
        self.frames += int(batch.numel())
        while len(self.train_rows["episode"]) < len(self.task.episodes):
            done = len(self.train_rows["episode"])
            row = {"episode": done, **self.task.episodes[done], "loss": math.nan, "entropy": math.nan}
            for c in runs.TRAIN_COLUMNS:
                self.train_rows[c].append(row[c])
            if (done + 1) % self.cfg.eval_every == 0:
                self.evaluate(experiment, done + 1)
        self.bar.update(self.frames, self.frames, self.wall + time.perf_counter() - self.t0, self.last_eval)

    def evaluate(self, experiment, done: int) -> None:
        policy = BenchMARLPolicy.from_state_dict(actor_state(experiment))
        ev = evaluate_policy(self.eval_env, policy, policy_generator(self.cfg.seed, STREAM_EVAL, done), self.schedule)
        for i, r in enumerate(ev):
            r = {"train_episode": done, "eval_index": i, **r}
            for c in runs.EVAL_COLUMNS:
                self.eval_rows[c].append(r[c])
        self.eval_list += ev
        self.last_eval = float(np.mean([r["return"] for r in ev]))
        runs.atomic_write_csv(self.run_dir / runs.EVALS_CSV, self.eval_rows, runs.EVAL_COLUMNS)
        self.manifest.update(episodes_done=done)
        runs.atomic_write_json(self.run_dir / runs.MANIFEST, self.manifest)

    def train_end(self, training_td) -> None:
        """The update's mean loss and entropy on the last finished episode (each batch finishes several)."""
        loss = sum(training_td.get(k).double().mean() for k in ("loss_objective", "loss_critic", "loss_entropy"))
        if self.train_rows["episode"]:
            self.train_rows["loss"][-1] = float(loss)
            self.train_rows["entropy"][-1] = float(training_td.get("entropy").double().mean())


@contextlib.contextmanager
def _library_quiet():
    """BenchMARL's own tqdm bar, TorchRL's info log and the libraries' version / deprecation warnings off while
    the run trains (our bar shows frames, steps/s, the last evaluation and the ETA)."""
    import functools
    import logging
    import warnings
    from unittest import mock

    import benchmarl.experiment.experiment as experiment_module

    torchrl_log = logging.getLogger("torchrl")
    level = torchrl_log.level
    torchrl_log.setLevel(logging.WARNING)
    try:
        with warnings.catch_warnings(), \
                mock.patch.object(experiment_module, "tqdm", functools.partial(experiment_module.tqdm, disable=True)):
            warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")
            warnings.filterwarnings("ignore", category=DeprecationWarning)
            yield
    finally:
        torchrl_log.setLevel(level)


CHECKPOINT_EVERY = 1  # batches between two checkpoints (a Hard batch: about 40 s of one core)


class _Stopped(Exception):
    """``stop_after`` reached at a checkpoint: the run returns as if interrupted."""


def train(cfg: TrainConfig, run_dir, progress: bool = True, stop_after: int | None = None) -> Path:
    """Train BenchMARL's MAPPO ``cfg`` into ``run_dir`` (resuming from its checkpoint.pt; a trained run is
    skipped).  ``stop_after``: return, as if interrupted, at the first checkpoint with that many training
    episodes done (for tests)."""
    require_library()
    from repro.algos.trainer import _say, _TrainProgress
    from repro.interop.merge_task import global_rng_saved

    run_dir = Path(run_dir)
    runs.read_own_manifest(run_dir, cfg)
    if runs.is_trained(run_dir):
        return run_dir
    run_dir.mkdir(parents=True, exist_ok=True)
    with runs.training_lock(run_dir):
        manifest = runs.read_own_manifest(run_dir, cfg)
        if runs.is_trained(run_dir):
            return run_dir
        ckpt_path = run_dir / runs.CHECKPOINT
        ckpt = runs.torch_load(ckpt_path, "delete it to restart the run") if ckpt_path.is_file() else None
        if ckpt is None or manifest is None:  # nothing to resume: an unfinished run's partial files go
            ckpt = None
            for name in (runs.EVALS_CSV, runs.TRAIN_CSV, runs.MODEL, runs.TEST_CSV, runs.TEST_JSON, runs.TIMING,
                         runs.CHECKPOINT):
                (run_dir / name).unlink(missing_ok=True)
            manifest = runs.new_manifest(cfg)
            manifest["versions"].update({p: runs._dist_version(p) for p in LIBRARY_PACKAGES})
        else:
            manifest = runs.begin_segment(manifest, ckpt["episodes_done"])
            if progress:
                _say(f"resuming {run_dir} from frame {ckpt['frames']} (episode {ckpt['episodes_done']})")
        runs.atomic_write_json(run_dir / runs.MANIFEST, manifest)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            with global_rng_saved(), _library_quiet(), tempfile.TemporaryDirectory() as scratch, \
                    _TrainProgress(progress, runs.run_name(cfg), cfg.max_frames(),
                                   ckpt["frames"] if ckpt else 0) as bar:
                _train(cfg, run_dir, manifest, scratch, bar, ckpt, stop_after)
        except _Stopped:
            pass
        finally:
            torch.set_num_threads(threads)
    return run_dir


def resumable_experiment(on_checkpoint, rngs: dict | None, **kwargs):
    """BenchMARL's ``Experiment(**kwargs)`` that calls ``on_checkpoint(experiment)`` where BenchMARL would save
    its own checkpoint (the end of an iteration, every ``checkpoint_interval`` frames) and whose ``run`` starts
    from the global RNG states ``rngs`` (a resumed run) instead of seeding them (a new run)."""
    from benchmarl.experiment import Experiment
    from benchmarl.utils import seed_everything

    from repro.interop.merge_task import set_global_rngs

    class ResumableExperiment(Experiment):
        def run(self):  # Experiment.run, but a resumed run keeps its RNG states
            if rngs is None:
                seed_everything(self.seed)
            else:
                set_global_rngs(rngs)
            try:
                self._collection_loop()
            except BaseException:
                self.close()
                raise

        def _save_experiment(self):
            on_checkpoint(self)

    return ResumableExperiment(**kwargs)


def collector_envs(experiment) -> list:
    """The collector's envs (``merge_task.PaddedMergeEnv``), in the order the serial env steps them."""
    return [wrapper._env for wrapper in experiment.collector.env.base_env._envs]


def checkpoint_state(experiment) -> dict:
    """What the checkpoint holds of the experiment besides our rows (module doc)."""
    from repro.interop.merge_task import global_rngs

    collector = experiment.collector
    return {"experiment": experiment.state_dict(),
            "optimizers": {g: {name: opt.state_dict() for name, opt in opts.items()}
                           for g, opts in experiment.optimizers.items()},
            "rngs": global_rngs(), "carrier": collector._carrier.to_dict(),
            "traj_id": int(collector._traj_pool._traj_id), "envs": [e.snapshot() for e in collector_envs(experiment)]}


def load_checkpoint_state(experiment, ckpt: dict) -> None:
    """Put a freshly built experiment (the run's configs and seed) where :func:`checkpoint_state` left it."""
    experiment.load_state_dict(ckpt["experiment"])
    for g, opts in experiment.optimizers.items():
        for name, opt in opts.items():
            opt.load_state_dict(ckpt["optimizers"][g][name])
    collector = experiment.collector
    collector._carrier.update(ckpt["carrier"])
    collector._traj_pool._traj_id.fill_(ckpt["traj_id"])
    envs = collector_envs(experiment)
    if len(envs) != len(ckpt["envs"]):
        raise ValueError(f"the checkpoint has {len(ckpt['envs'])} collector envs, the run {len(envs)}")
    for env, snapshot in zip(envs, ckpt["envs"], strict=True):
        env.restore(snapshot)


def _train(cfg: TrainConfig, run_dir: Path, manifest: dict, scratch, bar, ckpt, stop_after) -> None:
    from repro.interop.merge_task import ForwardingCallback

    experiment_cfg, algorithm_cfg, model_cfg = benchmarl_configs(cfg, scratch)
    experiment_cfg.checkpoint_interval = cfg.frames_per_batch * CHECKPOINT_EVERY
    task = merge_task(cfg)
    log = RunLog(cfg, task, run_dir, manifest, bar)
    if ckpt is not None:
        log.load_state(ckpt)

    def on_checkpoint(experiment) -> None:
        if experiment.total_frames >= cfg.max_frames():
            return  # the last batch: the collector has closed its envs, and the run's files follow
        log.add_wall()
        runs.atomic_torch_save(run_dir / runs.CHECKPOINT, {**checkpoint_state(experiment), **log.state()})
        manifest.update(episodes_done=log.episodes_done, frames=experiment.total_frames)
        runs.atomic_write_json(run_dir / runs.MANIFEST, manifest)  # just after the checkpoint, as the trainer's
        if stop_after is not None and log.episodes_done >= stop_after:
            raise _Stopped

    experiment = resumable_experiment(on_checkpoint, ckpt["rngs"] if ckpt else None, task=task,
                                      algorithm_config=algorithm_cfg, model_config=model_cfg, seed=cfg.seed,
                                      config=experiment_cfg, callbacks=[ForwardingCallback(log)])
    if ckpt is not None:
        load_checkpoint_state(experiment, ckpt)
    experiment.run()
    log.add_wall()
    runs.atomic_write_csv(run_dir / runs.TRAIN_CSV, log.train_rows, runs.TRAIN_COLUMNS, runs.TRAIN_FLOAT_FORMAT)
    runs.atomic_write_csv(run_dir / runs.EVALS_CSV, log.eval_rows, runs.EVAL_COLUMNS)
    runs.atomic_torch_save(run_dir / runs.MODEL, actor_state(experiment))
    runs.update_timing(run_dir, evals=runs.wall_clock_means(log.eval_list))
    manifest.update(episodes_done=log.episodes_done, frames=experiment.total_frames, wall_time_s=round(log.wall, 3),
                    steps_per_s=round(experiment.total_frames / log.wall, 1), status=runs.RunStatus.COMPLETE,
                    finished=runs.utc_now())
    runs.atomic_write_json(run_dir / runs.MANIFEST, manifest)
    (run_dir / runs.CHECKPOINT).unlink(missing_ok=True)  # nothing resumes a complete run
    log.eval_env.close()
