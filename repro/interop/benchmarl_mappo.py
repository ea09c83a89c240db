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
machine: the same files.  No checkpoint: BenchMARL's ``state_dict`` keeps neither the optimisers nor the
RNGs, so a resumed run would not be the run; an interrupted run starts over (the same command).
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
        self.frames, self.last_eval, self.t0 = 0, None, time.perf_counter()

    def batch_collected(self, experiment, batch) -> None:
        self.frames += int(batch.numel())
        while len(self.train_rows["episode"]) < len(self.task.episodes):
            done = len(self.train_rows["episode"])
            row = {"episode": done, **self.task.episodes[done], "loss": math.nan, "entropy": math.nan}
            for c in runs.TRAIN_COLUMNS:
                self.train_rows[c].append(row[c])
            if (done + 1) % self.cfg.eval_every == 0:
                self.evaluate(experiment, done + 1)
        self.bar.update(self.frames, self.frames, time.perf_counter() - self.t0, self.last_eval)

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


def train(cfg: TrainConfig, run_dir, progress: bool = True, stop_after: int | None = None) -> Path:
    """Train BenchMARL's MAPPO ``cfg`` into ``run_dir`` (a trained run is skipped; an unfinished one starts over).
    ``stop_after`` is not supported (no checkpoint to stop at)."""
    if stop_after is not None:
        raise ValueError("benchmarl-mappo has no checkpoint: stop_after does not apply")
    require_library()
    from repro.algos.trainer import _TrainProgress
    from repro.interop.merge_task import global_rng_saved

    run_dir = Path(run_dir)
    runs.read_own_manifest(run_dir, cfg)
    if runs.is_trained(run_dir):
        return run_dir
    run_dir.mkdir(parents=True, exist_ok=True)
    with runs.training_lock(run_dir):
        if runs.is_trained(run_dir):
            return run_dir
        for name in (runs.EVALS_CSV, runs.TRAIN_CSV, runs.MODEL, runs.TEST_CSV, runs.TEST_JSON, runs.TIMING):
            (run_dir / name).unlink(missing_ok=True)  # an unfinished run's partial files: it starts over
        manifest = runs.new_manifest(cfg)
        manifest["versions"].update({p: runs._dist_version(p) for p in LIBRARY_PACKAGES})
        runs.atomic_write_json(run_dir / runs.MANIFEST, manifest)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            with global_rng_saved(), _library_quiet(), tempfile.TemporaryDirectory() as scratch, \
                    _TrainProgress(progress, runs.run_name(cfg), cfg.max_frames(), 0) as bar:
                _train(cfg, run_dir, manifest, scratch, bar)
        finally:
            torch.set_num_threads(threads)
    return run_dir


def _train(cfg: TrainConfig, run_dir: Path, manifest: dict, scratch, bar) -> None:
    from benchmarl.experiment import Experiment

    from repro.interop.merge_task import ForwardingCallback

    experiment_cfg, algorithm_cfg, model_cfg = benchmarl_configs(cfg, scratch)
    task = merge_task(cfg)
    log = RunLog(cfg, task, run_dir, manifest, bar)
    t0 = time.perf_counter()
    experiment = Experiment(task=task, algorithm_config=algorithm_cfg, model_config=model_cfg, seed=cfg.seed,
                            config=experiment_cfg, callbacks=[ForwardingCallback(log)])
    experiment.run()
    wall = time.perf_counter() - t0
    runs.atomic_write_csv(run_dir / runs.TRAIN_CSV, log.train_rows, runs.TRAIN_COLUMNS, runs.TRAIN_FLOAT_FORMAT)
    runs.atomic_write_csv(run_dir / runs.EVALS_CSV, log.eval_rows, runs.EVAL_COLUMNS)
    runs.atomic_torch_save(run_dir / runs.MODEL, actor_state(experiment))
    runs.update_timing(run_dir, evals=runs.wall_clock_means(log.eval_list))
    manifest.update(episodes_done=len(log.train_rows["episode"]), frames=experiment.total_frames,
                    wall_time_s=round(wall, 3), steps_per_s=round(experiment.total_frames / wall, 1),
                    status=runs.RunStatus.COMPLETE, finished=runs.utc_now())
    runs.atomic_write_json(run_dir / runs.MANIFEST, manifest)
    log.eval_env.close()
