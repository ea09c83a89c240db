"""``repro train --algo benchmarl-mappo``: a short BenchMARL training on Easy is a normal run directory,
deterministic, tested by our protocol (the paper's 30 test episodes): the ``interop`` tests need the extra (tox -e
interop); without it the command is a one-line error."""

import random

import numpy as np
import pandas as pd
import pytest
import torch

from repro import algorithms, runs
from repro.algos import evaluate
from repro.algos.config import BenchMARLMAPPOConfig
from repro.cli import main

# the library's defaults but 1,000 frames a batch: 2 iterations of 45 x 3 minibatch steps
SHORT = ["--algo", "benchmarl-mappo", "--mode", "easy", "--episodes", "20", "--frames-per-batch", "1000",
         "--eval-every", "5"]
FILES = (runs.EVALS_CSV, runs.TRAIN_CSV, runs.MODEL)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """The short run, trained through the CLI, and the global RNG states around the training."""
    run_dir = tmp_path_factory.mktemp("interop") / "run"
    random.seed(11)
    np.random.seed(11)
    torch.manual_seed(11)
    before = (random.getstate(), np.random.get_state()[1].copy(), torch.random.get_rng_state())
    assert main(["train", *SHORT, "--run-dir", str(run_dir)]) == 0
    after = (random.getstate(), np.random.get_state()[1].copy(), torch.random.get_rng_state())
    return run_dir, before, after


@pytest.mark.interop
def test_a_short_training_is_a_normal_run(trained):
    run_dir, _, _ = trained
    manifest = runs.read_manifest(run_dir)
    assert manifest["status"] == "complete" and manifest["frames"] == 2000
    assert manifest["versions"]["benchmarl"] == "1.5.2" and manifest["versions"]["torchrl"] == "0.11.1"
    cfg = BenchMARLMAPPOConfig(mode="easy", episodes=20, frames_per_batch=1000, eval_every=5)
    assert manifest["run_id"] == runs.run_id(cfg) and manifest["config_hash"] == runs.config_hash(cfg)
    log = pd.read_csv(run_dir / runs.TRAIN_CSV)
    assert list(log.columns) == list(runs.TRAIN_COLUMNS) and manifest["episodes_done"] == len(log)
    assert log["episode"].tolist() == list(range(len(log))) and log["steps"].sum() <= 2000
    assert log["loss"].notna().sum() == 2  # one update per batch, on its last finished episode
    assert not (run_dir / runs.CHECKPOINT).exists()  # deleted when the run completes
    evals = pd.read_csv(run_dir / runs.EVALS_CSV)
    points = sorted(set(evals["train_episode"]))
    assert points == list(range(5, len(log) + 1, 5)) and (evals.groupby("train_episode").size() == 3).all()
    assert evals[evals["train_episode"] == 5][["seed", "n_cav"]].values.tolist() == [[0, 1], [20, 2], [40, 3]]


@pytest.mark.interop
def test_the_run_is_tested_by_our_protocol(trained):
    run_dir, _, _ = trained
    summary = evaluate.test_run(run_dir, progress=False)
    test = pd.read_csv(run_dir / runs.TEST_CSV)
    assert summary["episodes"] == 30 and test["seed"].tolist() == list(evaluate.TEST_SEEDS)
    assert runs.is_complete(run_dir)
    assert summary["collision_rate"]["mean"] == pytest.approx(test["crashed"].mean())


@pytest.mark.interop
def test_the_same_seed_gives_the_same_files_and_the_caller_rngs_are_kept(trained, tmp_path):
    run_dir, before, after = trained
    assert before[0] == after[0] and np.array_equal(before[1], after[1]) and torch.equal(before[2], after[2])
    again = tmp_path / "again"
    assert main(["train", *SHORT, "--run-dir", str(again)]) == 0
    for name in FILES:
        assert (again / name).read_bytes() == (run_dir / name).read_bytes(), name


@pytest.mark.interop
def test_a_trained_run_is_skipped_and_the_policy_is_ours(trained, capsys):
    run_dir, _, _ = trained
    assert main(["train", *SHORT, "--run-dir", str(run_dir)]) == 0
    assert "already complete" in capsys.readouterr().out
    policy = algorithms.get("benchmarl-mappo").policy_entry()(run_dir / runs.MODEL)
    obs = np.zeros((3, 5, 5), np.float32)
    assert policy.act(obs, np.ones((3, 5), bool), np.array([0.0, 0.5, 0.999])).shape == (3,)


@pytest.mark.interop
def test_an_interrupted_run_resumes_to_the_files_of_an_uninterrupted_one(tmp_path):
    """Killed (SIGKILL, in a process of its own) after its first checkpoint, then stopped at the next one, the run
    ends with the files of a run trained in one go."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from repro.interop import benchmarl_mappo

    cfg = BenchMARLMAPPOConfig(mode="easy", episodes=30, frames_per_batch=1000, eval_every=5)  # 3 batches
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    benchmarl_mappo.train(cfg, straight, progress=False)
    assert not (straight / runs.CHECKPOINT).exists()  # a complete run keeps none

    train = ("from repro.algos.config import BenchMARLMAPPOConfig as C; from repro.interop.benchmarl_mappo import "
             f"train; train(C(mode='easy', episodes=30, frames_per_batch=1000, eval_every=5), {str(resumed)!r}, "
             "progress=False)")
    proc = subprocess.Popen([sys.executable, "-c", train], env={**os.environ, "OMP_NUM_THREADS": "1"},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while not (resumed / runs.CHECKPOINT).is_file() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)  # mid-batch 2 (a batch takes seconds): what a session's end does
    finally:
        proc.wait()
    first = runs.torch_load(resumed / runs.CHECKPOINT, "")["episodes_done"]
    assert not runs.is_trained(resumed) and first > 0
    benchmarl_mappo.train(cfg, resumed, progress=False, stop_after=first + 1)  # stops at the next checkpoint
    second = runs.read_manifest(resumed)["episodes_done"]
    assert not runs.is_trained(resumed) and second > first
    benchmarl_mappo.train(cfg, resumed, progress=False)
    for name in FILES:
        assert (resumed / name).read_bytes() == (straight / name).read_bytes(), name
    manifest = runs.read_manifest(resumed)
    assert manifest["status"] == "complete" and manifest["frames"] == 3000
    assert [s["from_episode"] for s in manifest["segments"]] == [0, first, second]
    assert not (resumed / runs.CHECKPOINT).exists()


@pytest.mark.interop
def test_a_damaged_checkpoint_is_a_one_line_error(tmp_path, capsys):
    from repro.interop import benchmarl_mappo

    cfg = BenchMARLMAPPOConfig(mode="easy", episodes=20, frames_per_batch=1000, eval_every=5)
    run_dir = tmp_path / "run"
    benchmarl_mappo.train(cfg, run_dir, progress=False, stop_after=1)
    (run_dir / runs.CHECKPOINT).write_bytes(b"not a checkpoint")
    capsys.readouterr()
    assert main(["train", *SHORT, "--run-dir", str(run_dir)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "checkpoint.pt" in err[0] and "delete it to restart the run" in err[0]


def test_without_the_extra_training_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "benchmarl", None)  # as if not installed (import raises ImportError)
    code = main(["train", *SHORT, "--run-dir", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip().splitlines()
    fix = 'the interop extra (benchmarl is not installed): pip install -e ".[interop]"'
    assert code == 2 and len(err) == 1 and fix in err[0]
    assert not (tmp_path / "run").exists()  # nothing written
