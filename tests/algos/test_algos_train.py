"""End-to-end on the fast backend (Easy, short runs): determinism, resume, curriculum, test, errors."""

import gzip
import json

import numpy as np
import pandas as pd
import pytest
import torch

from repro import runs
from repro.algos import evaluate
from repro.algos.ma2c import TrainConfig, init_network, train

EPISODES, EVAL_EVERY = 300, 100
# timing fields, and the provenance of the training segments (a resumed run has one segment more)
TIMING = {"created", "finished", "wall_time_s", "steps_per_s", "segments"}


def cfg_(**kw):
    return TrainConfig(**{"mode": "easy", "episodes": EPISODES, "eval_every": EVAL_EVERY, **kw})


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted 300-episode run (seed 0)."""
    return train(cfg_(), tmp_path_factory.mktemp("ref") / runs.run_id(cfg_()), progress=False)


def _ckpt(run_dir):
    return torch.load(run_dir / runs.CHECKPOINT, weights_only=True)


def assert_same_run(a, b):
    """Every file's data identical (timing fields of the manifest and checkpoint aside)."""
    for name in (runs.TRAIN_CSV, runs.EVALS_CSV):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    ma, mb = runs.read_manifest(a), runs.read_manifest(b)
    strip = lambda m: {k: v for k, v in m.items() if k not in TIMING}  # noqa: E731
    assert strip(ma) == strip(mb)
    wa, wb = (torch.load(d / runs.MODEL, weights_only=True) for d in (a, b))
    assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
    ca, cb = _ckpt(a), _ckpt(b)
    assert all(torch.equal(ca["model"][k], cb["model"][k]) for k in wa)
    assert torch.equal(ca["generator"], cb["generator"])
    assert ca["train_rows"] == cb["train_rows"] and ca["eval_rows"] == cb["eval_rows"]
    sa, sb = ca["optimizer"]["state"], cb["optimizer"]["state"]
    assert all(torch.equal(sa[i][k], sb[i][k]) for i in sa for k in sa[i])
    assert ca["episodes_done"] == cb["episodes_done"] and ca["steps_done"] == cb["steps_done"]


def test_run_directory_contents(reference):
    m = runs.read_manifest(reference)
    assert m["status"] == "complete" and m["episodes_done"] == EPISODES and m["finished"]
    assert m["run_id"] == reference.name and m["config"] == cfg_().__dict__
    assert m["wall_time_s"] > 0 and m["steps_per_s"] > 0
    tr = pd.read_csv(reference / runs.TRAIN_CSV)
    assert list(tr.columns) == list(runs.TRAIN_COLUMNS) and list(tr["episode"]) == list(range(EPISODES))
    assert tr["n_cav"].between(1, 3).all() and tr["steps"].between(1, 100).all()
    assert np.isfinite(tr[["return", "avg_speed", "loss", "entropy"]].to_numpy()).all()
    assert (tr["interventions"] == 0).all() and runs.read_timing(reference)["train"]["supervisor_ms_mean"] == 0
    ev = pd.read_csv(reference / runs.EVALS_CSV)
    assert list(ev.columns) == list(runs.EVAL_COLUMNS)
    assert list(ev["train_episode"]) == [100] * 3 + [200] * 3 + [300] * 3
    assert list(ev["seed"]) == [0, 20, 40] * 3 and list(ev["n_cav"]) == [1, 2, 3] * 3
    assert gzip.decompress((reference / runs.TRAIN_CSV).read_bytes()).startswith(b"episode,n_cav,")
    assert runs.is_trained(reference) and not runs.is_complete(reference)


def test_same_seed_same_run_and_no_global_rng(reference, tmp_path):
    torch_state, np_state = torch.random.get_rng_state(), np.random.get_state()
    again = train(cfg_(), tmp_path / "again", progress=False)
    assert torch.equal(torch.random.get_rng_state(), torch_state)
    assert all(np.array_equal(a, b) for a, b in zip(np.random.get_state(), np_state, strict=True))
    assert (again / runs.EVALS_CSV).read_bytes() == (reference / runs.EVALS_CSV).read_bytes()
    assert (again / runs.TRAIN_CSV).read_bytes() == (reference / runs.TRAIN_CSV).read_bytes()


def test_different_seed_differs(reference, tmp_path):
    other = train(cfg_(seed=1), tmp_path / "other", progress=False)
    a, b = pd.read_csv(reference / runs.EVALS_CSV), pd.read_csv(other / runs.EVALS_CSV)
    assert not a[["return", "avg_speed", "steps"]].equals(b[["return", "avg_speed", "steps"]])


def test_interrupted_and_resumed_run_is_bit_identical(reference, tmp_path):
    d = tmp_path / runs.run_id(cfg_())
    train(cfg_(), d, progress=False, stop_after=150)  # checkpoint at 100, episodes 100-149 lost
    assert runs.read_manifest(d)["status"] == "running" and _ckpt(d)["episodes_done"] == 100
    assert not runs.is_trained(d) and not (d / runs.MODEL).exists()
    train(cfg_(), d, progress=False, stop_after=200)  # stops right on a checkpoint
    assert _ckpt(d)["episodes_done"] == 200
    train(cfg_(), d, progress=False)
    assert_same_run(reference, d)
    assert train(cfg_(), d, progress=False) == d  # trained: skipped


def test_run_dir_of_another_config_is_refused(reference):
    with pytest.raises(ValueError, match="holds run"):
        train(cfg_(seed=7), reference, progress=False)


def test_test_run(reference):
    summary = evaluate.test_run(reference, progress=False)
    t = pd.read_csv(reference / runs.TEST_CSV)
    assert list(t.columns) == list(runs.TEST_COLUMNS) and list(t["seed"]) == list(range(0, 600, 20))
    assert t["n_cav"].between(1, 3).all() and t["n_cav"].nunique() > 1  # random counts
    assert summary == json.loads((reference / runs.TEST_JSON).read_text())
    assert summary["episodes"] == 30 and summary["run_id"] == reference.name
    cr = summary["collision_rate"]
    assert cr["mean"] == t["crashed"].mean() and cr["ci_low"] <= cr["mean"] <= cr["ci_high"]
    assert summary["avg_speed"]["mean"] == pytest.approx(t["avg_speed"].mean())
    assert summary["merge_rate"] == t["merged"].mean() and "supervisor_ms_mean" not in summary
    assert runs.is_complete(reference)
    csv = (reference / runs.TEST_CSV).read_bytes()
    assert evaluate.test_run(reference, progress=False) == summary  # cached
    evaluate.test_run(reference, progress=False, force=True)
    assert (reference / runs.TEST_CSV).read_bytes() == csv  # deterministic


def test_curriculum_starts_from_the_parents_weights(tmp_path):
    parent = train(cfg_(mode="medium", episodes=20, eval_every=10), tmp_path / "parent", progress=False)
    child = cfg_(mode="hard", episodes=20, eval_every=10, init_from=str(parent))
    start = init_network(child).state_dict()
    final = torch.load(parent / runs.MODEL, weights_only=True)
    assert all(torch.equal(start[k], final[k]) for k in final)
    out = train(child, tmp_path / runs.run_id(child), progress=False)
    assert runs.is_trained(out) and out.name.endswith(runs.config_hash(child))
    assert runs.read_manifest(out)["name"].endswith("-cur")


def test_curriculum_parent_must_be_a_finished_run(tmp_path):
    with pytest.raises(ValueError, match="no such run directory"):
        train(cfg_(init_from=str(tmp_path / "nope")), tmp_path / "a", progress=False)
    unfinished = tmp_path / "unfinished"
    train(cfg_(episodes=20, eval_every=10), unfinished, progress=False, stop_after=10)
    with pytest.raises(ValueError, match="not a complete run"):
        train(cfg_(init_from=str(unfinished)), tmp_path / "b", progress=False)
    with pytest.raises(ValueError, match="not a trained run"):
        evaluate.test_run(unfinished, progress=False)
