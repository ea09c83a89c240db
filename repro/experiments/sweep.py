"""Train and test every run an artifact needs: idempotent ``run_one`` + pluggable launchers.

``sweep(["fig8"])`` collects the runs (curriculum parents included), orders them parents first, skips
complete ones and hands the rest to a launcher: ``local`` (a spawn process pool, one single-threaded run per
process, runs dispatched as soon as their parent is complete) or ``ray`` (the same ``run_one`` as Ray tasks
on whatever ``ray.init()`` finds: ``RAY_ADDRESS`` or a local instance). Every finished run rewrites
``<data_dir>/INDEX.csv``. ``train()`` resumes from its checkpoint, so re-running the same command after an
interruption continues where it stopped; a failed run is reported and its descendants are skipped, the
other runs go on.

Where runs live: the full budget in ``data/runs/`` (the committed cache), any other budget in the
git-ignored ``runs/<budget>/`` (``runs/smoke/``), so smoke runs never mix with the committed results even
though their run ids differ anyway (the episode count is part of the config hash).

Module import stays light (no numpy / torch) so a worker can pin its thread counts before they load.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from repro import algorithms, runs
from repro.experiments import registry
from repro.experiments.cache import Cache, write_index
from repro.experiments.errors import ReproUsageError
from repro.experiments.specs import RunSpec, default_data_dir, get_budget
from repro.protocol import power_seeds
from repro.runs import RunStatus

# A planned run's status besides the RunStatus values: complete, but a policy figure (Fig. 15) also needs
# its recorded episode (runs.POLICY_EPISODE), or a table or claim its high-power test set (runs.POWER_CSV)
TESTED = "tested"
POWER_DUE = "power test due"
_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")


def limit_threads() -> None:
    """One core per run: N runs on N cores beat one run fighting for them.

    numba reads NUMBA_NUM_THREADS again at every compilation and refuses a new value once its thread pool is
    running (a parallel kernel ran in this process, e.g. the bootstrap's): a process that has imported numba is
    limited through ``numba.set_num_threads`` instead of its environment."""
    import sys

    for v in _THREAD_VARS:
        if v != "NUMBA_NUM_THREADS" or "numba" not in sys.modules:
            os.environ[v] = "1"
    if "numba" in sys.modules:
        sys.modules["numba"].set_num_threads(1)
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def worker_init() -> None:
    """A pool worker: one thread, and Ctrl-C left to the parent, which stops the workers (one message, not a
    traceback from each; their runs resume from their checkpoints)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    limit_threads()


def stop_pool(pool) -> None:
    """Stop a process pool now: drop the queued work and terminate the workers (a run's lock dies with them)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(10)


# --- the training API (repro.algos) -------------------------------------------------------------
class Trainer:
    """Turns specs into complete run directories through repro.algos (train, then test_run)."""

    def run_dir(self, spec: RunSpec, data_dir: Path) -> Path:
        return Path(data_dir) / "runs" / spec.run_id

    def status(self, run_dir: Path) -> RunStatus:
        return runs.run_status(run_dir)

    def run(self, spec: RunSpec, data_dir: Path, record_episode: bool = False, power: bool = False) -> str:
        """Idempotent: train if not trained (resuming), test if not tested; returns the run id.
        ``record_episode``: also write policy_episode.csv (one test episode, for Fig. 15); ``power``: also play
        the high-power test set (test_power.csv, resuming a partial one)."""
        from repro.algos import evaluate

        data_dir = Path(data_dir)
        for s in spec.lineage():  # parents first; a no-op for finished ones
            d = self.run_dir(s, data_dir)
            if not runs.is_trained(d):
                algorithms.get(s.config.algo).train_entry()(s.train_config(data_dir), d, progress=False)
            if not runs.is_complete(d):
                evaluate.test_run(d, progress=False)  # the algorithm's own test driver if its row declares one
        d = self.run_dir(spec, data_dir)
        if power and not (d / runs.POWER_CSV).exists():
            evaluate.power_test_run(d, progress=False)
        if record_episode and not (d / runs.POLICY_EPISODE).exists():
            from repro.experiments.policy_episode import record_policy_episode

            record_policy_episode(d)
        return d.name


def run_one(spec: RunSpec, data_dir: Path | str = Path("data"), trainer: Trainer | None = None,
            record_episode: bool | None = None, power: bool | None = None) -> str:
    """Make one run complete in ``<data_dir>/runs/<run_id>/`` (and its curriculum parents); idempotent.
    ``record_episode`` (default: whether a policy figure uses the run) also records policy_episode.csv,
    ``power`` (default: whether a table or claim decided on the high-power test set uses it) plays that set."""
    limit_threads()
    if record_episode is None:
        record_episode = registry.needs_policy_episode(spec)
    if power is None:
        power = registry.needs_power_test(spec)
    return (trainer or Trainer()).run(spec, Path(data_dir), record_episode, power)


def _worker(trainer: Trainer, spec: RunSpec, data_dir: Path) -> str:
    limit_threads()
    return trainer.run(spec, data_dir, registry.needs_policy_episode(spec), registry.needs_power_test(spec))


# --- launchers ----------------------------------------------------------------------------------
class InlineLauncher:
    """jobs=1: run in this process (simplest to debug; Ctrl-C stops at once)."""

    capacity = 1

    def __init__(self, trainer, data_dir):
        self.trainer, self.data_dir, self._done = trainer, data_dir, []

    def submit(self, spec):
        try:
            # no limit_threads here: it would change the caller's process for good (train() pins torch
            # to one thread while it runs anyway)
            rid = self.trainer.run(spec, self.data_dir, registry.needs_policy_episode(spec),
                                   registry.needs_power_test(spec))
            self._done.append((spec, rid, None))
        except Exception as e:  # noqa: BLE001 - reported, the sweep goes on
            self._done.append((spec, None, e))
        return spec

    def wait(self, timeout):
        done, self._done = self._done, []
        return done

    def abort(self):
        pass

    def close(self):
        pass


class LocalLauncher:
    """A spawn process pool of ``jobs`` single-threaded workers (reused: importing torch + the compiled
    simulator costs seconds per process)."""

    def __init__(self, trainer, data_dir, jobs):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self.trainer, self.data_dir, self.capacity = trainer, data_dir, jobs
        self._new_pool = lambda: ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"),
                                                     initializer=worker_init)
        self.pool = self._new_pool()
        self.futures = {}
        self.retries: dict[RunSpec, int] = {}

    def submit(self, spec):
        fut = self.pool.submit(_worker, self.trainer, spec, self.data_dir)
        self.futures[fut] = spec
        return fut

    def wait(self, timeout):
        from concurrent.futures import FIRST_COMPLETED
        from concurrent.futures import wait as fwait
        from concurrent.futures.process import BrokenProcessPool

        if not self.futures:
            return []
        done, _ = fwait(list(self.futures), timeout=timeout, return_when=FIRST_COMPLETED)
        out, broken = [], []
        for fut in done:
            spec = self.futures.pop(fut)
            exc = fut.exception()
            if isinstance(exc, BrokenProcessPool):
                broken.append(spec)
            else:
                out.append((spec, None if exc else fut.result(), exc))
        if broken:
            # a worker died (OOM kill, segfault): the pool is unusable; restart it and resubmit the runs
            # that were in flight, twice at most each (they resume from their checkpoints)
            pending = broken + list(self.futures.values())
            self.futures.clear()
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = self._new_pool()
            for spec in pending:
                self.retries[spec] = self.retries.get(spec, 0) + 1
                if self.retries[spec] > 2:
                    out.append((spec, None, RuntimeError("worker process died 3 times")))
                else:
                    self.submit(spec)
        return out

    def abort(self):
        stop_pool(self.pool)

    def close(self):
        self.pool.shutdown(wait=True, cancel_futures=True)


class RayLauncher:
    """The same worker as Ray tasks (1 CPU each). ``data_dir`` must be a filesystem every node sees."""

    def __init__(self, trainer, data_dir, jobs):
        try:
            import ray
        except ImportError:
            raise ReproUsageError("executor 'ray' needs the optional extra: pip install 'repro[ray]'") \
                from None
        self.ray = ray
        if not ray.is_initialized():
            ray.init(address=os.environ.get("RAY_ADDRESS"), num_cpus=None if os.environ.get("RAY_ADDRESS")
                     else jobs, log_to_driver=False)
        self.task = ray.remote(num_cpus=1, max_retries=2)(_worker)
        self.capacity = max(int(ray.cluster_resources().get("CPU", jobs)), 1)
        self.trainer, self.data_dir = trainer, Path(data_dir).resolve()
        self.refs = {}

    def submit(self, spec):
        ref = self.task.remote(self.trainer, spec, self.data_dir)
        self.refs[ref] = spec
        return ref

    def wait(self, timeout):
        if not self.refs:
            return []
        ready, _ = self.ray.wait(list(self.refs), num_returns=1, timeout=timeout)
        out = []
        for ref in ready:
            spec = self.refs.pop(ref)
            try:
                out.append((spec, self.ray.get(ref), None))
            except Exception as e:  # noqa: BLE001
                out.append((spec, None, e))
        return out

    def abort(self):
        for ref in self.refs:
            self.ray.cancel(ref, force=True)

    def close(self):
        pass


# --- the sweep ----------------------------------------------------------------------------------
@dataclass
class PlannedRun:
    spec: RunSpec
    run_id: str
    status: str  # before the sweep: a RunStatus, or TESTED


@dataclass
class SweepResult:
    plan: list[PlannedRun]
    done: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)  # run id -> one-line error
    blocked: list[str] = field(default_factory=list)  # run ids whose parent failed
    skipped_artifacts: list[str] = field(default_factory=list)  # "fig16: reason"
    data_dir: Path = Path("data")

    @property
    def ok(self) -> bool:
        return not self.failed and not self.blocked


def plan(artifact_ids="all", budget="full", data_dir: Path | str | None = None,
         trainer: Trainer | None = None, algos: Iterable[str] | None = None) -> tuple[list[PlannedRun], list[str]]:
    """The runs of the artifacts (parents first) with their status; ``algos``: only those algorithms'
    runs (a curriculum parent is always of its child's algorithm, so none goes missing)."""
    trainer = trainer or Trainer()
    data_dir = Path(data_dir) if data_dir is not None else default_data_dir(budget)
    arts, skipped = registry.resolve(artifact_ids)
    specs = registry.runs_for([a.id for a in arts], budget) if arts else []
    if algos is not None:
        algos = set(algos)
        unknown = algos - set(algorithms.ALGORITHMS)
        if unknown:
            raise ValueError(f"unknown algo(s) {', '.join(sorted(unknown))}; "
                             f"choose from {', '.join(algorithms.ALGORITHMS)}")
        specs = [s for s in specs if s.config.algo in algos]
    out = []
    for s in specs:
        d = trainer.run_dir(s, data_dir)
        status = trainer.status(d)
        if status is RunStatus.COMPLETE and registry.needs_power_test(s) and not (d / runs.POWER_CSV).exists():
            status = POWER_DUE
        elif status is RunStatus.COMPLETE and registry.needs_policy_episode(s) and \
                not (d / runs.POLICY_EPISODE).exists():
            status = TESTED
        out.append(PlannedRun(s, d.name, status))
    return out, [msg for _, msg in skipped]


def sweep(artifact_ids: Iterable[str] | str = "all", budget: str = "full", jobs: int = 1,
          executor: str = "local", dry_run: bool = False, data_dir: Path | str | None = None,
          trainer: Trainer | None = None, progress: bool = True, poll_s: float = 5.0,
          algos: Iterable[str] | None = None) -> SweepResult:
    """Make every run of the artifacts complete (only ``algos``' runs if given); see the module docstring.
    ``data_dir`` defaults to ``data`` for the full budget and to the git-ignored ``runs/<budget>`` otherwise."""
    from rich.console import Console

    trainer = trainer or Trainer()
    data_dir = Path(data_dir) if data_dir is not None else default_data_dir(budget)
    console = Console(stderr=True, quiet=not progress)
    planned, skipped = plan(artifact_ids, budget, data_dir, trainer, algos)
    result = SweepResult(planned, skipped_artifacts=skipped, data_dir=data_dir)
    for msg in skipped:
        console.print(f"[yellow]skipping[/] {msg}")
    todo = [p for p in planned if p.status is not RunStatus.COMPLETE]
    n_done = len(planned) - len(todo)
    console.print(f"{len(planned)} runs ({get_budget(budget).name} budget) in {data_dir}: {n_done} complete, "
                  f"{len(todo)} to do")
    if dry_run:
        _print_plan(console, planned)
        return result
    if not todo:
        write_index(data_dir)
        return result

    if executor == "ray":
        launcher = RayLauncher(trainer, data_dir, jobs)
    elif executor == "local":
        launcher = InlineLauncher(trainer, data_dir) if jobs <= 1 else LocalLauncher(trainer, data_dir, jobs)
    else:
        raise ValueError(f"unknown executor {executor!r}; choose 'local' or 'ray'")
    try:
        _drive(launcher, todo, planned, result, data_dir, console, progress, poll_s)
    except KeyboardInterrupt:
        launcher.abort()  # the runs in flight keep their last checkpoints
        raise
    finally:
        launcher.close()
        write_index(data_dir)
    if result.failed or result.blocked:
        console.print(f"[red]{len(result.failed)} failed, {len(result.blocked)} not started "
                      "(parent failed)[/]; re-run the same command to retry")
    return result


def _drive(launcher, todo, planned, result, data_dir, console, progress, poll_s):
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    by_spec = {p.spec: p for p in planned}
    pending = {p.spec: p for p in todo}
    running: dict[RunSpec, int] = {}  # spec -> progress task
    failed: set[RunSpec] = set()
    # ETA in training episodes still to do (resumed runs count only their remaining episodes)
    base_eps = {p.spec: min(_episodes_done(data_dir, p.run_id), p.spec.config.episodes) for p in todo}
    # a high-power test set still to play counts as its episodes (one costs about a training episode), so a sweep
    # of power tests only has an ETA too
    left = {p.spec: max(p.spec.config.episodes - base_eps[p.spec], 1) + _power_episodes(p, data_dir) for p in todo}

    # runs with many descendants first, so curriculum chains do not end up alone on the last core
    n_desc = {p.spec: sum(1 for q in todo if p.spec in q.spec.lineage()[:-1]) for p in todo}
    order = {p.spec: i for i, p in enumerate(todo)}

    def ready(s: RunSpec) -> bool:
        return s.parent is None or (s.parent not in pending and s.parent not in running)

    cols = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
            TimeRemainingColumn())
    with Progress(*cols, console=console, disable=not progress, refresh_per_second=1) as bar:
        total_eps, done_eps = sum(left.values()), 0  # episodes of the whole sweep / of its finished runs
        overall = bar.add_task(f"runs 0/{len(todo)}", total=total_eps)
        started = time.monotonic()

        def episodes_now() -> dict[RunSpec, int]:  # one manifest read per running run
            return {s: _episodes_done(data_dir, by_spec[s].run_id) for s in running}

        def live_eps(now: dict[RunSpec, int]) -> int:  # episodes this sweep trained in the runs still training
            return sum(max(e - base_eps[s], 0) for s, e in now.items())

        while pending or running:
            for s in sorted((s for s in pending if ready(s)), key=lambda s: (-n_desc[s], order[s])):
                if s.parent in failed:
                    failed.add(s)
                    result.blocked.append(pending.pop(s).run_id)
                elif len(running) < launcher.capacity:
                    running[s] = bar.add_task(f"  {s.name}", total=max(s.config.episodes, 1))
                    pending.pop(s)
                    launcher.submit(s)
            if not running:
                if pending:  # unreachable with a topological plan; never spin
                    result.blocked += [p.run_id for p in pending.values()]
                break
            for spec, _rid, exc in launcher.wait(timeout=poll_s):
                rid = by_spec[spec].run_id
                bar.remove_task(running.pop(spec))
                if exc is None:
                    result.done.append(rid)
                    done_eps += left[spec]
                    write_index(data_dir)
                    elapsed = time.monotonic() - started
                    # the ETA also in the log of a sweep run without a terminal (nohup); the runs still training
                    # count with their episodes so far, else the first lines predict many times the real time
                    left_s = _eta_s(elapsed, done_eps + live_eps(episodes_now()), total_eps)
                    eta = f", ETA {_fmt(left_s)}" if left_s is not None else ""
                    console.print(f"done {len(result.done)}/{len(todo)} {rid} (sweep time {_fmt(elapsed)}{eta})",
                                  soft_wrap=True)
                else:
                    failed.add(spec)
                    result.failed[rid] = f"{type(exc).__name__}: {exc}".splitlines()[0]
                    console.print(f"[red]failed[/] {spec.name} ({rid}): {result.failed[rid]}", soft_wrap=True)
            now = episodes_now()
            for s, task in running.items():
                bar.update(task, completed=now[s])
            bar.update(overall, completed=done_eps + live_eps(now),
                       description=f"runs {len(result.done)}/{len(todo)}")


def _power_episodes(p: PlannedRun, data_dir: Path) -> int:
    """The high-power test episodes a planned run still has to play (0 when it needs none or has it)."""
    if not registry.needs_power_test(p.spec) or (Path(data_dir) / "runs" / p.run_id / runs.POWER_CSV).exists():
        return 0
    return len(power_seeds(p.spec.config.algo))


def _eta_s(elapsed_s: float, done_eps: int, total_eps: int) -> float | None:
    """Seconds left at the rate so far, or None before any progress and once everything is done."""
    frac = done_eps / total_eps if total_eps else 1.0
    return elapsed_s * (1 - frac) / frac if 0 < frac < 1 else None


def _episodes_done(data_dir: Path, run_id: str) -> int:
    m = runs.peek_manifest(Path(data_dir) / "runs" / run_id) or {}
    return int(m.get("episodes_done") or 0)


def _fmt(s: float) -> str:
    h, r = divmod(int(s), 3600)
    return f"{h}h{r // 60:02d}m" if h else f"{r // 60}m{r % 60:02d}s"


def _print_plan(console, planned: list[PlannedRun]) -> None:
    from rich.table import Column, Table

    t = Table("#", Column("run id", overflow="fold"), "status", Column("curriculum parent", overflow="fold"))
    ids = {p.spec: p.run_id for p in planned}
    for i, p in enumerate(planned, 1):
        parent = ids.get(p.spec.parent, "") if p.spec.parent else ""
        t.add_row(str(i), p.run_id, p.status, parent)
    console.print(t)


def cached_status(artifact_ids="all", budget="full", data_dir=None) -> dict[str, str]:
    """run name -> status from the cache alone (no torch); used by notebooks."""
    data_dir = Path(data_dir) if data_dir is not None else default_data_dir(budget)
    cache = Cache(data_dir)
    arts, _ = registry.resolve(artifact_ids)
    out = {}
    for s in registry.runs_for([a.id for a in arts], budget):
        r = cache.find(s)
        out[s.name] = r.status if r else RunStatus.NEW
    return out


__all__ = ["PlannedRun", "SweepResult", "Trainer", "cached_status", "limit_threads", "plan", "run_one",
           "sweep"]
