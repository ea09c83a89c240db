"""The sweep: dry run, dependency order, idempotence, failure isolation, resume, INDEX.csv, launchers."""

import csv
import dataclasses
import json
import os

import pytest

from repro import algorithms, runs
from repro.experiments import registry
from repro.experiments.cache import INDEX_COLUMNS
from repro.experiments.errors import NotBuildableError
from repro.experiments.specs import Budget
from repro.experiments.sweep import _eta_s, limit_threads, plan, run_one, sweep

from helpers.fake_trainer import FakeTrainer, fake_cache, write_fake_run

TINY = Budget("tiny", episodes=10, eval_every=5)


def calls(path):
    return path.read_text().split() if path.exists() else []


def index(data_dir):
    with open(data_dir / "INDEX.csv") as f:
        return list(csv.DictReader(f))


def test_index_is_a_function_of_the_results_not_of_wall_clock(tmp_path):
    """The same runs give the same INDEX.csv bytes however long they took (timings stay in the manifests)."""
    from repro.experiments.cache import write_index

    data = tmp_path / "data"
    sweep(["fig9"], budget="smoke", data_dir=data, trainer=FakeTrainer(), progress=False)
    before = (data / "INDEX.csv").read_bytes()
    for m in (data / "runs").glob("*/manifest.json"):
        man = json.loads(m.read_text())
        man.update(wall_time_s=man["wall_time_s"] + 123.4, steps_per_s=1.0, finished="2099-01-01T00:00:00+00:00")
        m.write_text(json.dumps(man))
    write_index(data)
    assert (data / "INDEX.csv").read_bytes() == before
    assert not any("time" in c for c in INDEX_COLUMNS)


def test_dry_run_lists_the_plan_and_writes_nothing(tmp_path):
    res = sweep(["fig9"], budget="smoke", data_dir=tmp_path, trainer=FakeTrainer(), dry_run=True, progress=False)
    assert len(res.plan) == 9  # 3 Hard from scratch, 3 Medium parents, 3 Hard with curriculum
    assert {p.status for p in res.plan} == {"new"}
    assert not (tmp_path / "runs").exists() and not (tmp_path / "INDEX.csv").exists()
    pos = {p.spec: i for i, p in enumerate(res.plan)}
    assert all(pos[p.spec.parent] < pos[p.spec] for p in res.plan if p.spec.parent)
    # the real trainer names runs with the training API's ids
    planned, _ = plan(["fig9"], "smoke", tmp_path)
    assert [p.run_id for p in planned] == [p.spec.run_id for p in planned]


def test_sweep_then_rerun_trains_nothing(tmp_path):
    log = tmp_path / "calls.txt"
    data = tmp_path / "data"
    res = sweep(["fig9"], budget="smoke", data_dir=data, trainer=FakeTrainer(calls=log), progress=False)
    assert res.ok and len(res.done) == 9 and len(calls(log)) == 9
    trained = calls(log)
    # parents are trained before their children
    for p in res.plan:
        if p.spec.parent is not None:
            parent_id = next(q.run_id for q in res.plan if q.spec == p.spec.parent)
            assert trained.index(parent_id) < trained.index(p.run_id)
    rows = index(data)
    assert tuple(rows[0]) == INDEX_COLUMNS and len(rows) == 9
    assert {r["status"] for r in rows} == {"complete"}
    assert all(r["collision_rate"] != "" for r in rows)
    cur = [r for r in rows if r["init_from"]]
    assert len(cur) == 3 and all(r["mode"] == "hard" and "medium" in r["init_from"] for r in cur)

    again = sweep(["fig9", "fig10"], budget="smoke", data_dir=data, trainer=FakeTrainer(calls=log),
                  progress=False)
    assert again.ok and again.done == [] and len(calls(log)) == 9
    assert {p.status for p in again.plan} == {"complete"}


def test_shared_runs_are_trained_once(tmp_path):
    log = tmp_path / "calls.txt"
    sweep(["fig8", "table1"], budget="smoke", data_dir=tmp_path, trainer=FakeTrainer(calls=log), progress=False)
    assert len(calls(log)) == len(set(calls(log))) == 18 + 12


def test_a_failed_run_loses_nothing_and_blocks_only_its_children(tmp_path):
    bad = "ma2c-medium-local-wc200-s2000"
    res = sweep(["fig9"], budget="smoke", data_dir=tmp_path, trainer=FakeTrainer(fail={bad}), progress=False)
    assert not res.ok
    assert len(res.failed) == 1 and bad in next(iter(res.failed)) and "fake failure" in next(iter(res.failed.values()))
    assert len(res.blocked) == 1 and "hard" in res.blocked[0] and "s2000" in res.blocked[0]
    assert len(res.done) == 7
    assert sum(r["status"] == "complete" for r in index(tmp_path)) == 7
    # the same command resumes: only the two missing runs are made
    log = tmp_path / "calls.txt"
    again = sweep(["fig9"], budget="smoke", data_dir=tmp_path, trainer=FakeTrainer(calls=log), progress=False)
    assert again.ok and len(again.done) == 2 and len(calls(log)) == 2


def test_partial_and_untested_runs_are_resumed(tmp_path):
    t = FakeTrainer()
    (spec,) = [s for s in registry.runs_for(["fig9"], "smoke") if s.config.mode == "hard" and s.parent is None][:1]
    d = t.run_dir(spec, tmp_path)
    write_fake_run(d, spec, episodes_done=200, test=False)
    assert t.status(d) == "running"  # started, not finished: training again resumes it
    planned, _ = plan(["fig9"], "smoke", tmp_path, trainer=t)
    assert {p.run_id: p.status for p in planned}[d.name] == "running"
    res = sweep(["fig9"], budget="smoke", data_dir=tmp_path, trainer=t, progress=False)
    assert res.ok and t.status(d) == "complete"


def test_a_complete_run_missing_its_policy_episode_is_revisited(tmp_path):
    t = fake_cache(tmp_path, ["fig15"], budget="smoke")
    (spec,) = registry.get("fig15").specs()
    d = t.run_dir(spec.with_budget("smoke"), tmp_path)
    (d / "policy_episode.csv").unlink()
    planned, _ = plan(["fig15"], "smoke", tmp_path, trainer=t)
    assert sorted(p.status for p in planned) == ["complete", "tested"]
    res = sweep(["fig15"], budget="smoke", data_dir=tmp_path, trainer=t, progress=False)
    assert res.done == [d.name] and (d / "policy_episode.csv").exists()


def test_process_pool(tmp_path):
    res = sweep(["fig9"], budget="smoke", data_dir=tmp_path, trainer=FakeTrainer(), jobs=2, progress=False)
    assert res.ok and len(res.done) == 9
    assert len(index(tmp_path)) == 9


def test_unbuildable_artifact_fails_before_training(tmp_path, monkeypatch):
    unbuildable = dataclasses.replace(registry.get("fig13"), source="not_buildable", reason="not built yet")
    monkeypatch.setattr(registry, "ARTIFACTS", {**registry.ARTIFACTS, "fig13": unbuildable})
    with pytest.raises(NotBuildableError, match="fig13 is not buildable yet: not built yet"):
        sweep(["fig13"], budget="smoke", data_dir=tmp_path, progress=False)
    assert not tmp_path.joinpath("runs").exists()
    res = sweep("all", budget="smoke", data_dir=tmp_path, dry_run=True, progress=False)
    assert any(m.startswith("fig13") for m in res.skipped_artifacts)
    assert {p.spec.config.algo for p in res.plan} == set(algorithms.ALGORITHMS)  # table3 still needs every one


def test_run_one_trains_tests_and_is_idempotent(tmp_path):
    """The real training API at a tiny budget: parent first, ids, files, a second call does nothing."""
    (spec,) = registry.get("fig9").groups[1].specs[:1]  # Hard with curriculum, seed 0
    spec = spec.with_budget(TINY)
    rid = run_one(spec, tmp_path)
    d = tmp_path / "runs" / rid
    assert rid == spec.run_id and runs.is_complete(d)
    parent = tmp_path / "runs" / spec.parent.run_id
    assert runs.is_complete(parent)
    manifest = runs.read_manifest(d)
    assert manifest["config"]["init_from"] == str(parent) and manifest["config"]["episodes"] == 10
    assert json.loads((d / "test.json").read_text())["episodes"] == 30
    stamp = {f: os.stat(f).st_mtime_ns for f in d.iterdir()}
    assert run_one(spec, tmp_path) == rid
    assert {f: os.stat(f).st_mtime_ns for f in d.iterdir()} == stamp


def test_limit_threads(monkeypatch):
    import torch

    for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.delenv(v, raising=False)
    threads = torch.get_num_threads()
    try:
        limit_threads()
        assert os.environ["OMP_NUM_THREADS"] == os.environ["MKL_NUM_THREADS"] == "1"
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(threads)


def test_only_some_algorithms(tmp_path):
    planned, _ = plan(["table3"], "smoke", tmp_path, FakeTrainer(), algos=["mpc"])
    assert len(planned) == 3 and {p.spec.config.algo for p in planned} == {"mpc"}  # deterministic: one per density
    planned, _ = plan(["fig9"], "smoke", tmp_path, FakeTrainer(), algos=["ma2c"])
    assert len(planned) == 9  # the curriculum parents come along (same algorithm)
    with pytest.raises(ValueError, match="unknown algo"):
        plan(["table3"], "smoke", tmp_path, FakeTrainer(), algos=["dqn"])


def test_each_finished_run_is_logged_with_the_sweep_eta(tmp_path, capsys):
    """A sweep without a terminal (nohup > log) still says what finished and how long the rest will take."""
    sweep(["fig9"], budget="smoke", data_dir=tmp_path, trainer=FakeTrainer(), progress=True)
    done = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("done ")]
    assert len(done) == 9 and done[0].startswith("done 1/9 ")
    assert all(", ETA " in ln for ln in done[:-1]) and ", ETA" not in done[-1]


def test_eta_is_the_rate_so_far_over_what_is_left():
    assert _eta_s(600.0, 1, 4) == 1800.0  # a quarter in 10 min: 30 min to go
    assert _eta_s(600.0, 0, 4) is None and _eta_s(600.0, 4, 4) is None and _eta_s(1.0, 0, 0) is None


def test_limiting_threads_after_a_parallel_kernel_keeps_numba_compiling(tmp_path):
    """run_one limits the threads of its own process; after numba's pool runs (the bootstrap's parallel kernel)
    a changed NUMBA_NUM_THREADS would make every later compilation raise: a fresh process shows it does not."""
    import os
    import subprocess
    import sys

    code = ("import numpy as np, numba\n"
            "from repro.bootstrap_kernel import resample_sums\n"
            "resample_sums(np.ones(4), 3, np.uint64(1))\n"
            "from repro.experiments.sweep import limit_threads\n"
            "limit_threads()\n"
            "f = numba.njit(lambda x: x + 1)\n"
            "assert f(1) == 2 and numba.get_num_threads() == 1\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    env.pop("NUMBA_NUM_THREADS", None)
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
