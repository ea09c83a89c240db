"""The training loop of every learning algorithm (MA2C, MAA2C, MAPPO, MAACKTR): run directory, checkpoint and
resume, the evaluation schedule, progress, and the curriculum parent's checks.

An algorithm is a *learner* class built from the run's config (its network initialised by
:func:`init_network`, the curriculum parent's weights included):

- ``.policy`` acts: ``act(obs, mask, uniforms)`` (a :class:`repro.algos.nets.NumpyMLPPolicy`);
- ``.update(buffer) -> (loss, entropy)`` learns from one episode's transitions and re-syncs the policy;
- ``.state_dict()`` / ``.load_state_dict()`` are its checkpoint entries; their ``"model"`` entry is the final
  model.pt;
- optional ``.scene_rows``: record the scene's global state in the buffer for a centralised critic.

Randomness (DECISIONS.md §1): no global RNG.  Training episode k resets the env with
``SeedSequence([seed, k])``; the policy samples from its own ``torch.Generator`` (streams derived from the
run seed: init, training, evaluation at each training episode, test); evaluation never touches the training
stream, so runs are bit-identical (on one machine and BLAS), also across an interruption and resume.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from repro import algorithms, runs
from repro.algos.evaluate import (
    STREAM_EVAL,
    STREAM_INIT,
    STREAM_TRAIN,
    EpisodeBuffer,
    eval_schedule,
    evaluate_policy,
    policy_generator,
    run_episode,
)
from repro.envs import make_env
from repro.scenario import MAX_CAV_BY_LANES, obs_shape


def init_network(cfg, network_class) -> nn.Module:
    """The network a run starts from: fresh (init stream of the run seed) or the curriculum parent's
    final weights (``init_from``; the parent must be a finished run)."""
    g, lanes = policy_generator(cfg.seed, STREAM_INIT), cfg.task.lanes
    # only MA2C's network takes n_obs: the benchmarks' configs have one through lane (no lanes field)
    net = network_class(g, n_obs=obs_shape(lanes)[0]) if lanes != 1 else network_class(g)
    if cfg.init_from is not None:
        net.load_state_dict(parent_weights(cfg))
    return net


def parent_weights(cfg) -> dict:
    """The final weights (model.pt) of the curriculum parent ``cfg.init_from``, a finished run of the same
    algorithm family (MA2C for ma2c, else the algorithm itself)."""
    parent = check_parent(cfg)
    return runs.torch_load(parent / runs.MODEL, f"restore it or train the parent run {parent.name} again")


def check_parent(cfg) -> Path:
    """The curriculum parent's run directory, after checking it is a finished run of this algorithm (and
    variant: MAPPO's two variants' critics differ) with as many through lanes (ValueError otherwise)."""
    parent = Path(cfg.init_from)
    if not parent.is_dir():
        raise ValueError(f"init_from {cfg.init_from}: no such run directory")
    if not runs.is_trained(parent):
        raise ValueError(f"init_from {cfg.init_from}: not a complete run (training unfinished or no model.pt)")
    parent_cfg = runs.read_manifest(parent).get("config", {})
    if parent_cfg.get("lanes", 1) != cfg.task.lanes:
        raise ValueError(f"init_from {cfg.init_from}: parent has {parent_cfg.get('lanes', 1)} through lane(s), "
                         f"this run {cfg.task.lanes}")
    algo = parent_cfg.get("algo")
    if algo != cfg.algo:
        raise ValueError(f"init_from {cfg.init_from}: parent algo {algo!r} has no {algorithms.get(cfg.algo).label} "
                         "weights")
    variant = parent_cfg.get("variant", runs.LATER_FIELDS["variant"])  # a run made before the variants: coded
    if variant != getattr(cfg, "variant", variant):
        raise ValueError(f"init_from {cfg.init_from}: a {variant} {algorithms.get(algo).label} run, this run is "
                         f"{cfg.variant}")
    return parent


def train(cfg, run_dir, learner_cls, progress: bool = True, stop_after: int | None = None) -> Path:
    """Train ``learner_cls(cfg)`` into ``run_dir`` (resuming from its checkpoint.pt; a trained run is skipped).
    ``stop_after``: return, as if interrupted, once that many episodes are done (for tests)."""
    run_dir = Path(run_dir)
    runs.read_own_manifest(run_dir, cfg)
    if runs.is_trained(run_dir):
        return run_dir
    if cfg.init_from is not None:
        check_parent(cfg)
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

    env, eval_env = make_env(cfg.task), make_env(cfg.task)
    lanes = cfg.task.lanes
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
