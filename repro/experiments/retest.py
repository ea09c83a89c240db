"""Re-test cached runs with the current code: the regression check that re-executes.

A run's final test (``test.csv``) is a pure function of its model, its config and the code: the episode
seeds and the policy's generator stream are fixed.  Re-testing a cached model must reproduce its test.csv
exactly, cell for cell as written, except the columns that time something (:data:`TIMING_COLUMNS`).  So a
change of the simulator, the reward, the supervisor or an algorithm's acting shows up as a difference.

- :func:`retest`: one run, all its test episodes or some (the default suite re-tests a fixed stratified set,
  ``tests/experiments/test_exp_retest.py``);
- :func:`retest_cache`: every tested run of a cache into a *shadow cache* (fresh test.csv / test.json, the
  other files linked), on which ``repro check --rerun`` checks the tolerance bands: the bands then judge
  numbers the current code produced.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, field
from pathlib import Path

from repro import runs
from repro.protocol import write_test

# Columns of test.csv that measure wall-clock time (machine- and load-dependent): never compared.
TIMING_COLUMNS = ("supervisor_ms",)
TESTED_FILES = (runs.TEST_CSV, runs.TEST_JSON)
# Columns of train.csv.gz that are the learner's own float32 statistics of an update (a mean over the batch):
# torch's CPU kernels sum a reduction in an order set by the machine's vector width (AVX2 or AVX-512, MKL's
# code path), so on another CPU these move in the 7th-8th significant digit while every action, reward and
# episode stays the same.  Compared within LEARNER_ATOL + LEARNER_RTOL * |cached| (the loss sums terms of both
# signs, so a small loss needs the absolute floor: K-FAC's moves 6e-7 at 0.02) instead of as written.
LEARNER_COLUMNS = ("loss", "entropy")
LEARNER_RTOL, LEARNER_ATOL = 1e-5, 1e-6


@dataclass
class Retest:
    run_id: str
    episodes: int  # re-tested episodes
    differences: list[str] = field(default_factory=list)  # one line each, at most a few per run

    @property
    def equal(self) -> bool:
        return not self.differences

    def __str__(self) -> str:
        return f"{self.run_id}: " + ("equal" if self.equal else "; ".join(self.differences))


def _read(text: str):
    import pandas as pd

    return pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)  # cells as written


def differences(cached_csv: str, fresh_csv: str, timing=TIMING_COLUMNS, limit: int = 3) -> list[str]:
    """How a fresh test.csv differs from the cached one, on the cached rows of the fresh seeds, every column
    but ``timing``; [] when equal."""
    cached, fresh = _read(cached_csv), _read(fresh_csv)
    cols = [c for c in cached.columns if c not in timing]
    if [c for c in fresh.columns if c not in timing] != cols:
        return [f"columns {list(fresh.columns)} != cached {list(cached.columns)}"]
    by_seed = cached.set_index("seed", drop=False)
    missing = [s for s in fresh["seed"] if s not in by_seed.index]
    if missing:
        return [f"seeds {missing[:3]} not in the cached test.csv"]
    cached = by_seed.loc[list(fresh["seed"])].reset_index(drop=True)
    out = []
    for c in cols:
        for i in (cached[c] != fresh[c]).to_numpy().nonzero()[0]:
            out.append(f"seed {fresh['seed'][i]} {c}: {fresh[c][i]} != cached {cached[c][i]}")
    return _capped(out, limit)


def _capped(lines: list[str], limit: int) -> list[str]:
    """The first ``limit`` difference lines, and how many more there were."""
    return lines[:limit] + ([f"(+{len(lines) - limit} more)"] if len(lines) > limit else [])


def training_log_differences(cached_csv: str, fresh_csv: str, limit: int = 3) -> list[str]:
    """How a re-derived training log (train.csv.gz's text, its first rows) differs from the cached one's rows of
    the same episodes: every column exactly as written, but :data:`TIMING_COLUMNS` (not compared) and
    :data:`LEARNER_COLUMNS` (within ``LEARNER_ATOL + LEARNER_RTOL * |cached|``); [] when equal."""
    cached, fresh = _read(cached_csv), _read(fresh_csv)
    if list(fresh.columns) != list(cached.columns):
        return [f"columns {list(fresh.columns)} != cached {list(cached.columns)}"]
    if len(fresh) > len(cached):
        return [f"{len(fresh)} episodes re-derived, {len(cached)} cached"]
    cached = cached.iloc[:len(fresh)].reset_index(drop=True)
    out = []
    for c in fresh.columns:
        if c in TIMING_COLUMNS:
            continue
        if c in LEARNER_COLUMNS:
            a, b = fresh[c].astype(float).to_numpy(), cached[c].astype(float).to_numpy()
            bad = (abs(a - b) > LEARNER_ATOL + LEARNER_RTOL * abs(b)).nonzero()[0]
        else:
            bad = (cached[c] != fresh[c]).to_numpy().nonzero()[0]
        out += [f"episode {fresh['episode'][i]} {c}: {fresh[c][i]} != cached {cached[c][i]}" for i in bad]
    return _capped(out, limit)


def fresh_rows(run_dir: Path, seeds=None) -> list[dict]:
    """The run's test episodes (all, or those of ``seeds``) played by the current code; nothing written."""
    from repro.algos import evaluate

    return evaluate.test_rows(run_dir, seeds)


def rows_csv(rows: list[dict]) -> str:
    """test.csv's text of episode rows, written as ``repro.algos.evaluate.write_test`` writes it."""

    return runs.csv_text({k: [r[k] for r in rows] for k in runs.TEST_COLUMNS}, runs.TEST_COLUMNS)


def cached_test(run_dir: Path) -> str:
    """The cached test.csv's text, after checking it against the run contract (``DamagedFileError``)."""
    runs.read_run_csv(run_dir, runs.TEST_CSV)
    return (run_dir / runs.TEST_CSV).read_text()


def retest(run_dir: Path | str, seeds=None) -> Retest:
    """Re-test a cached run (all test episodes, or those of ``seeds``) and compare with its test.csv."""
    run_dir = Path(run_dir)
    cached = cached_test(run_dir)
    rows = fresh_rows(run_dir, seeds)
    return Retest(run_dir.name, len(rows), differences(cached, rows_csv(rows)))


# --- the whole cache --------------------------------------------------------------------------------------
def tested_runs(data_dir: Path) -> list[Path]:
    """The cache's run directories with a final test (test.csv) and a manifest, sorted by run id."""
    runs_dir = Path(data_dir) / "runs"
    return sorted(d for d in runs_dir.iterdir() if (d / runs.TEST_CSV).is_file() and (d / runs.MANIFEST).is_file())


def _shadow_links(run_dir: Path, shadow_dir: Path, retested: bool = True) -> None:
    """Link the run's files into its shadow directory: all but its test files when it is ``retested``."""
    shadow_dir.mkdir(parents=True, exist_ok=True)
    for f in run_dir.iterdir():
        if f.is_file() and not (retested and f.name in TESTED_FILES):
            os.symlink(f.resolve(), shadow_dir / f.name)


def _retest_into(run_dir: Path, shadow_dir: Path) -> Retest:
    """Re-test one run; write its fresh test.csv / test.json into the shadow run directory."""
    cached = cached_test(run_dir)
    rows = fresh_rows(run_dir)
    write_test(shadow_dir, runs.read_manifest(run_dir), rows)
    return Retest(run_dir.name, len(rows), differences(cached, rows_csv(rows)))


def retest_cache(data_dir: Path | str, shadow: Path | str, jobs: int = 1, progress: bool = True,
                 only=None) -> list[Retest]:
    """Re-test every tested run of ``data_dir`` into the shadow cache ``shadow`` (``shadow/runs/<id>/``: fresh
    test.csv and test.json, every other file a link to the cached one; untested runs linked as they are), with
    ``jobs`` worker processes; one :class:`Retest` per re-tested run, in run-id order.  ``only``: re-test just
    these run directories (by name)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    data_dir, shadow = Path(data_dir), Path(shadow)
    tested = tested_runs(data_dir)
    if only is not None:  # some runs (names of run directories); the others' cached test is linked as it is
        tested = [d for d in tested if d.name in {Path(o).name for o in only}]
    names = {d.name for d in tested}
    for d in sorted((data_dir / "runs").iterdir()):
        if d.is_dir():
            _shadow_links(d, shadow / "runs" / d.name, retested=d.name in names)
    results: dict[str, Retest] = {}
    cols = (TextColumn("re-test {task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    with Progress(*cols, disable=not progress, transient=False) as bar:
        task = bar.add_task(f"{len(tested)} runs", total=len(tested))
        for r in _map(_retest_into, [(d, shadow / "runs" / d.name) for d in tested], jobs):
            results[r.run_id] = r
            bar.advance(task)
    return [results[d.name] for d in tested]


def _map(fn, args: list[tuple], jobs: int):
    """``fn(*a)`` for each ``a``, in this process (jobs 1) or a spawn pool of single-threaded workers; yields
    results as they finish."""
    if jobs <= 1:
        for a in args:
            yield fn(*a)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from repro.experiments.sweep import stop_pool, worker_init

    pool = ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"), initializer=worker_init)
    try:
        for fut in as_completed([pool.submit(fn, *a) for a in args]):
            yield fut.result()
    except BaseException:  # Ctrl-C or a failed re-test: do not wait for the others
        stop_pool(pool)
        raise
    pool.shutdown()
