"""Test helpers: a fake trainer that writes structurally valid run directories in milliseconds.

``FakeTrainer`` follows the run contract (``repro.runs``: manifest.json, train.csv.gz, evals.csv, model.pt,
test.csv, test.json) with synthetic numbers drawn from the spec, so the sweep's scheduling and every figure
and table can be tested without training. Module-level and picklable: it also runs in the process pool.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

from repro import algorithms, runs
from repro.experiments.sweep import Trainer
from repro.protocol import power_seeds
from repro.runs import RunStatus

TEST_EPISODES = 30


def _digest(spec) -> str:
    return hashlib.sha1(spec.run_id.encode()).hexdigest()[:10]


class FakeTrainer(Trainer):
    """``fail``: run names whose training raises; ``calls``: file in which each trained run id is logged."""

    def __init__(self, fail=(), calls: Path | None = None):
        self.fail = frozenset(fail)
        self.calls = calls

    def __hash__(self):
        return hash((self.fail, self.calls))

    def __eq__(self, other):
        return isinstance(other, FakeTrainer) and (self.fail, self.calls) == (other.fail, other.calls)

    def run(self, spec, data_dir, record_episode: bool = False, power: bool = False) -> str:
        data_dir = Path(data_dir)
        for s in spec.lineage():
            d = self.run_dir(s, data_dir)
            st = self.status(d)
            if st in (RunStatus.NEW, RunStatus.RUNNING):
                if s.name in self.fail:
                    raise RuntimeError(f"fake failure of {s.name}")
                if self.calls is not None:
                    with open(self.calls, "a") as f:
                        f.write(d.name + "\n")
                write_fake_run(d, s, self.run_dir(s.parent, data_dir) if s.parent else None)
            elif st is RunStatus.TRAINED:
                write_fake_test(d, s)
        d = self.run_dir(spec, data_dir)
        if power:
            write_fake_power(d, spec)
        if record_episode:
            write_fake_policy_episode(d)
        return d.name


def _quality(spec) -> float:
    """A made-up 'how good' in [0, 1] so fake curves differ by config in the direction the paper says."""
    cfg = spec.config
    q = 0.6 if cfg.reward == "local" else 0.3
    q += 0.2 if cfg.tn is not None else 0.0
    q += 0.1 if spec.parent is not None else 0.0
    q -= {"easy": 0.0, "medium": 0.1, "hard": 0.2}.get(cfg.mode, 0.0)
    return min(max(q, 0.05), 1.0)


def write_fake_run(run_dir: Path, spec, parent_dir: Path | None = None, episodes_done: int | None = None,
                   test: bool = True) -> Path:
    import numpy as np
    import pandas as pd

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    cfg = spec.config
    rng = np.random.default_rng(int(_digest(spec), 16) % 2**32)
    n_ep = cfg.episodes if episodes_done is None else episodes_done
    q = _quality(spec)
    ep = np.arange(n_ep)
    prog = 1 - np.exp(-ep / max(cfg.episodes / 4, 1))
    speed = 18 + 6 * q * prog + rng.normal(0, 0.5, n_ep)
    pd.DataFrame({"episode": ep, "n_cav": rng.integers(1, 4, n_ep), "steps": 100, "return": 60 * q * prog,
                  "avg_speed": speed, "crashed": rng.random(n_ep) < 0.1 * (1 - q), "merged": True,
                  "interventions": 0, "loss": 0.0, "entropy": 1.0}
                 ).to_csv(run_dir / runs.TRAIN_CSV, index=False)
    rows = []
    if cfg.eval_every > 0:
        for k, te in enumerate(range(cfg.eval_every, n_ep + 1, cfg.eval_every)):
            p = 1 - np.exp(-te / max(cfg.episodes / 4, 1))
            for i, s in enumerate((0, 20, 40)[: cfg.eval_episodes]):
                rows.append({"train_episode": te, "eval_index": k, "seed": s, "n_cav": i + 1,
                             "return": 70 * q * p + rng.normal(0, 3), "avg_speed": 18 + 6 * q * p,
                             "crashed": False, "steps": 100, "merged": True, "interventions": 0})
    evals = pd.DataFrame(rows, columns=list(runs.EVAL_COLUMNS))
    runs.atomic_write_text(run_dir / runs.EVALS_CSV, evals.to_csv(index=False))
    trained = n_ep >= cfg.episodes
    if trained:
        runs.atomic_write_bytes(run_dir / runs.MODEL, b"")  # a placeholder: the readers only need it to exist
    manifest = {"run_id": run_dir.name, "name": spec.name, "config_hash": _digest(spec), "seed": cfg.seed,
                # every field, as a real manifest has
                "config": dataclasses.asdict(spec.train_config(run_dir.parent.parent)),
                "status": RunStatus.COMPLETE if trained else RunStatus.RUNNING, "episodes_done": n_ep,
                **({"eval_only": True} if not algorithms.get(cfg.algo).learns else {}),  # as a real MPC manifest
                "wall_time_s": 1.0, "steps_per_s": 1000.0}
    runs.atomic_write_text(run_dir / runs.MANIFEST, json.dumps(manifest, indent=1))
    if trained and test:
        write_fake_test(run_dir, spec)
    return run_dir


def _fake_episodes(spec, seeds, offset: int):
    """(episode frame, the generator after it) of made-up test episodes"""
    import numpy as np
    import pandas as pd

    rng = np.random.default_rng(int(_digest(spec), 16) % 2**32 + offset)
    q = _quality(spec)
    n = len(seeds)
    crashed = rng.random(n) < 0.2 * (1 - q)
    return pd.DataFrame({"seed": np.asarray(seeds), "n_cav": rng.integers(1, 4, n),
                         "return": 60 * q + rng.normal(0, 5, n), "avg_speed": 19 + 6 * q + rng.normal(0, 1, n),
                         "crashed": crashed, "steps": np.where(crashed, 50, 100), "merged": ~crashed,
                         "interventions": 0}), rng


def write_fake_power(run_dir: Path, spec) -> None:
    """A made-up high-power test set (test_power.csv) with the real set's seeds."""

    df, _ = _fake_episodes(spec, power_seeds(spec.config.algo), 2)
    runs.atomic_write_text(Path(run_dir) / runs.POWER_CSV, df.to_csv(index=False))


def write_fake_test(run_dir: Path, spec) -> None:
    import numpy as np

    df, rng = _fake_episodes(spec, [20 * k for k in range(TEST_EPISODES)], 1)
    n = len(df)
    runs.atomic_write_text(Path(run_dir) / runs.TEST_CSV, df.to_csv(index=False))
    if spec.config.tn:  # what the decision-time pass records (repro.experiments.decision_time)
        ms = 0.01 * spec.config.tn + 0.01 * rng.random()
        runs.atomic_write_text(Path(run_dir) / runs.TIMING, json.dumps(
            {"decision_time": {"supervisor_ms_median": ms, "sim_step_ms_median": 0.1, "ratio": ms / 0.1}}))

    def ci(x):
        return {"mean": float(np.mean(x)), "ci_low": float(np.min(x)), "ci_high": float(np.max(x))}

    summary = {"episodes": n, "collision_rate": ci(df.crashed.astype(float)), "avg_speed": ci(df.avg_speed),
               "return": ci(df["return"]), "merge_rate": float(df.merged.mean())}
    runs.atomic_write_text(Path(run_dir) / runs.TEST_JSON, json.dumps(summary, indent=1))


def write_fake_policy_episode(run_dir: Path) -> None:
    """A made-up policy_episode.csv: 4 CAVs and 3 HDVs driving along the main road and the ramp."""
    import pandas as pd

    rows = []
    for step in range(101):
        for v in range(7):
            cav = v < 4
            x = 10 + 40 * v + (20 + v) * step * 0.2
            y = 0.0 if v % 2 == 0 or x > 320 else 4.0
            rows.append({"step": step, "vehicle": v, "is_cav": int(cav), "x": x, "y": y, "speed": 20.0 + v,
                         "lane": 0, "crashed": 0, "action": 1 if cav and step else -1})
    pd.DataFrame(rows).to_csv(Path(run_dir) / runs.POLICY_EPISODE, index=False)


def fake_cache(data_dir: Path, artifact_ids, budget="smoke", missing=(), partial=()) -> FakeTrainer:
    """Write fake complete runs for the artifacts, except run names in ``missing`` (absent) and
    ``partial`` (half trained, untested)."""
    from repro.experiments import registry

    t = FakeTrainer()
    for s in registry.topological(s.with_budget(budget) for a in artifact_ids
                                  for s in registry.get(a).specs()):
        if s.name in missing:
            continue
        d = t.run_dir(s, data_dir)
        parent = t.run_dir(s.parent, data_dir) if s.parent else None
        if s.name in partial:
            write_fake_run(d, s, parent, episodes_done=s.config.episodes // 2, test=False)
        else:
            write_fake_run(d, s, parent)
            if registry.needs_policy_episode(s):
                write_fake_policy_episode(d)
            if registry.needs_power_test(s):
                write_fake_power(d, s)
    return t
