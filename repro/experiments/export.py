"""``repro export marl-eval OUT.json``: cached runs in marl-eval's raw-data layout (Gorsane et al. 2022; the JSON
that marl-eval's ``data_process_pipeline`` reads, and that BenchMARL and Mava write).

The layout (marl-eval's README, "Data Structure for Raw Experiment data")::

    {environment: {task: {algorithm: {run: {"step_1": {"step_count": int, metric: [per eval episode], ...},
                                            ..., "step_k": {...},
                                            "absolute_metrics": {metric: [per test episode], ...}}}}}}

Ours: environment :data:`ENVIRONMENT`; task the traffic density, ``_lanes2`` appended for two through lanes;
algorithm the run's name without density, lanes and seed (e.g. ``ma2c-local-wc200-tn8-cur``, ``mappo-global-wc200-
standard``: every setting of the run that its name carries); run ``seed_<seed>`` (``_<config hash>`` appended
when two cached runs would share the key).  A step is one in-training evaluation (evals.csv, its 3 episodes),
``step_count`` the environment steps (policy steps) trained until then (train.csv.gz); ``absolute_metrics`` are
the final test's 30 episodes (test.csv: 10 x the 3 evaluation episodes, marl-eval's convention).  An
evaluation-only run (the MPC) has only ``absolute_metrics``.  Metrics per episode: ``return`` (the global
reward's sum), ``avg_speed`` (m/s), ``collision`` (1 if a CAV crashed), ``merged`` (1 if every ramp CAV merged).
Only complete runs (trained and tested) are exported.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from repro import runs
from repro.runs import RunRecord, RunStatus
from repro.scenario import NAME as ENVIRONMENT  # the on-ramp merge scenario of Chen et al. 2023

METRICS = {"return": "return", "avg_speed": "avg_speed", "collision": "crashed", "merged": "merged"}  # -> column
ABSOLUTE = "absolute_metrics"


def task_name(config: dict) -> str:
    """The marl-eval task of a run: its density, ``_lanes2`` with two through lanes."""
    lanes = config.get("lanes", 1)
    return config["mode"] + ("" if lanes == 1 else f"_lanes{lanes}")


def algorithm_name(record: RunRecord) -> str:
    """The run's name (repro.runs.run_name) without its density, through lanes and seed (the task's and the run's):
    the algorithm and its settings."""
    cfg = record.config
    algo, name = cfg["algo"], record.manifest.get("name") or record.run_id.rsplit("-", 1)[0]
    tokens = name[len(algo) + 1:].split("-")
    if tokens and tokens[0] == cfg["mode"]:
        tokens = tokens[1:]
    dropped = {f"s{cfg['seed']}", f"lanes{cfg.get('lanes', 1)}"}
    return "-".join([algo] + [t for t in tokens if t not in dropped])


def _metrics(frame) -> dict:
    return {m: [float(v) for v in frame[c].astype(float)] for m, c in METRICS.items()}


def run_entry(record: RunRecord) -> dict:
    """One run's steps (in training order) and absolute metrics."""
    entry = {}
    evals = record.evals()
    if not evals.empty:
        steps = np.cumsum(record.train_log(["steps"])["steps"].to_numpy(np.int64))
        for i, (episode, ev) in enumerate(evals.groupby("train_episode", sort=True), start=1):
            entry[f"step_{i}"] = {"step_count": int(steps[min(int(episode), steps.size) - 1]), **_metrics(ev)}
    entry[ABSOLUTE] = _metrics(record.test_episodes())
    return entry


def marl_eval_dict(records, progress: bool = False) -> dict:
    """The marl-eval raw-data dict of ``records`` (complete runs; others are skipped), in a fixed order."""
    from rich.console import Console
    from rich.progress import track

    out: dict = {ENVIRONMENT: {}}
    ordered = sorted(records, key=lambda r: r.run_id)
    for record in track(ordered, description="export", console=Console(stderr=True), disable=not progress):
        if record.status is not RunStatus.COMPLETE:
            continue
        algos = out[ENVIRONMENT].setdefault(task_name(record.config), {})
        run_key = f"seed_{record.config['seed']}"
        per_run = algos.setdefault(algorithm_name(record), {})
        if run_key in per_run:
            run_key += f"_{record.manifest.get('config_hash', record.run_id.rsplit('-', 1)[-1])}"
        per_run[run_key] = run_entry(record)
    return out


def artifact_records(artifact_id: str, data_dir) -> list[RunRecord]:
    """The cached complete runs of an artifact (its declared runs at the full budget; missing ones skipped)."""
    from repro.experiments import registry
    from repro.experiments.cache import Cache

    cache = Cache(data_dir)
    return [r for s in registry.runs_for(artifact_id) if (r := cache.complete(s)) is not None]


def export_marl_eval(out, data_dir, artifact: str | None = None, progress: bool = False) -> tuple[Path, int]:
    """Write the marl-eval JSON of every complete cached run (or an artifact's) to ``out``; (path, runs)."""
    from repro.experiments.cache import Cache

    records = artifact_records(artifact, data_dir) if artifact else list(Cache(data_dir).records.values())
    data = marl_eval_dict(records, progress)
    n = sum(len(r) for t in data[ENVIRONMENT].values() for r in t.values())
    text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    return runs.atomic_write_text(out, text + "\n"), n
