"""The training loop every learning algorithm shares (repro.algos.trainer), on one short Easy run per entry of
the ALGORITHMS table and variant: the run directory, determinism without the global RNG, interrupted and
resumed runs bit-identical (with the learner's own checkpoint state), the final test, curriculum parents,
and the CLI."""

import dataclasses
import gzip
import importlib
import json
import shutil

import numpy as np
import pandas as pd
import pytest
import torch
from algo_test_helpers import CASE_IDS, CASES, case_config, same

from repro import algorithms, runs
from repro.algorithms import ALGORITHMS
from repro.algos import evaluate
from repro.algos.config import CONFIGS, VARIANTS
from repro.cli import main

EPISODES, EVAL_EVERY = 24, 8
# timing fields, and the provenance of the training segments (a resumed run has one segment more)
TIMING = {"created", "finished", "wall_time_s", "steps_per_s", "segments"}
CHECKPOINT_TIMING = {"wall_time_s", "wall_clock"}
LEARNERS = {"ma2c": "MA2C", "maa2c": "MAA2C"}  # the learner classes of the algorithms without variants


def cfg_(case, **kw):
    return case_config(case, **{"episodes": EPISODES, "eval_every": EVAL_EVERY, **kw})


def train(cfg, run_dir, **kw):
    return algorithms.get(cfg.algo).train_entry()(cfg, run_dir, progress=False, **kw)


def learner_class(case):
    name, variant = case
    module = importlib.import_module(ALGORITHMS[name].train.partition(":")[0])
    return getattr(module, LEARNERS[name]) if variant is None else module.LEARNERS[variant]


def _ckpt(run_dir) -> dict:
    return torch.load(run_dir / runs.CHECKPOINT, weights_only=True)


def assert_same_run(a, b):
    """Every file's data identical (timing fields of the manifest and checkpoint aside)."""
    for name in (runs.TRAIN_CSV, runs.EVALS_CSV, runs.MODEL):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    strip = lambda m: {k: v for k, v in m.items() if k not in TIMING}  # noqa: E731
    assert strip(runs.read_manifest(a)) == strip(runs.read_manifest(b))
    ca, cb = ({k: v for k, v in _ckpt(d).items() if k not in CHECKPOINT_TIMING} for d in (a, b))
    assert same(ca, cb)


def assert_learner_state(case, ckpt):
    """The learner's own checkpoint entries after ``episodes_done`` episodes: one update per episode (coded
    MAPPO and MAACKTR: one step per agent), standard MAPPO one per batch of 3 with the rest pending."""
    name, variant = case
    done = ckpt["episodes_done"]
    agent_steps = sum(ckpt["train_rows"]["n_cav"][:done])
    if name in LEARNERS:
        assert {int(s["step"]) for s in ckpt["optimizer"]["state"].values()} == {done}
    elif (name, variant) == ("mappo", "coded"):
        assert ckpt["updates"] == done  # the target refresh every 3rd: mid cycle at 8 and 16
        assert {int(s["step"]) for s in ckpt["optimizer"]["actor"]["state"].values()} == {agent_steps}
    elif name == "mappo":
        assert ckpt["updates"] == done // 3 and len(ckpt["pending"]) == done % 3
    else:  # K-FAC: mid eigendecomposition cycle (every 10 steps) at the checkpoints
        assert ckpt["optimizer"]["steps"] == (done if variant == "standard" else agent_steps)


@pytest.fixture(scope="module", params=CASES, ids=CASE_IDS)
def case(request):
    return request.param


@pytest.fixture(scope="module")
def reference(case, tmp_path_factory):
    """An uninterrupted 24-episode run (seed 0)."""
    return train(cfg_(case), tmp_path_factory.mktemp("ref") / runs.run_id(cfg_(case)))


def test_run_directory_contents(case, reference):
    name, variant = case
    cfg = cfg_(case)
    m = runs.read_manifest(reference)
    assert m["status"] == "complete" and m["episodes_done"] == EPISODES and m["finished"]
    assert m["run_id"] == reference.name and m["config"] == dataclasses.asdict(cfg)
    assert reference.name.startswith(f"{name}-easy-{cfg.reward}-wc200-{'standard-' * (variant == 'standard')}s0-")
    assert m["wall_time_s"] > 0 and m["steps_per_s"] > 0
    tr = pd.read_csv(reference / runs.TRAIN_CSV)
    assert list(tr.columns) == list(runs.TRAIN_COLUMNS) and list(tr["episode"]) == list(range(EPISODES))
    assert tr["n_cav"].between(1, 3).all() and tr["steps"].between(1, 100).all()
    assert np.isfinite(tr[["return", "avg_speed", "entropy"]].to_numpy()).all()
    # the loss of an episode that completes no batch (standard MAPPO) is NaN
    batched = case == ("mappo", "standard")
    assert tr["loss"].isna().sum() == (EPISODES - EPISODES // 3 if batched else 0)
    assert (tr["interventions"] == 0).all() and runs.read_timing(reference)["train"]["supervisor_ms_mean"] == 0
    ev = pd.read_csv(reference / runs.EVALS_CSV)
    assert list(ev.columns) == list(runs.EVAL_COLUMNS)
    assert list(ev["train_episode"]) == [8] * 3 + [16] * 3 + [24] * 3
    assert list(ev["seed"]) == [0, 20, 40] * 3 and list(ev["n_cav"]) == [1, 2, 3] * 3
    assert gzip.decompress((reference / runs.TRAIN_CSV).read_bytes()).startswith(b"episode,n_cav,")
    assert runs.is_trained(reference) and not runs.is_complete(reference)
    assert_learner_state(case, _ckpt(reference))


def test_same_seed_same_run_and_no_global_rng(case, reference, tmp_path):
    torch_state, np_state = torch.random.get_rng_state(), np.random.get_state()
    again = train(cfg_(case), tmp_path / "again")
    assert torch.equal(torch.random.get_rng_state(), torch_state)
    assert all(np.array_equal(a, b) for a, b in zip(np.random.get_state(), np_state, strict=True))
    assert_same_run(reference, again)


def test_different_seed_differs(case, reference, tmp_path):
    other = train(cfg_(case, seed=1, episodes=EVAL_EVERY), tmp_path / "other")  # up to the first evaluation
    a, b = pd.read_csv(reference / runs.EVALS_CSV), pd.read_csv(other / runs.EVALS_CSV)
    columns = ["return", "avg_speed", "steps"]
    assert not a[a["train_episode"] == EVAL_EVERY][columns].reset_index(drop=True).equals(b[columns])


def test_interrupted_and_resumed_run_is_bit_identical(case, reference, tmp_path):
    d = tmp_path / reference.name
    train(cfg_(case), d, stop_after=12)  # checkpoint at 8, episodes 8-11 lost
    ckpt = _ckpt(d)
    assert runs.read_manifest(d)["status"] == "running" and ckpt["episodes_done"] == 8
    assert not runs.is_trained(d) and not (d / runs.MODEL).exists()
    assert_learner_state(case, ckpt)
    train(cfg_(case), d, stop_after=16)  # stops right on a checkpoint
    assert _ckpt(d)["episodes_done"] == 16
    train(cfg_(case), d)
    assert_same_run(reference, d)
    assert train(cfg_(case), d) == d  # trained: skipped


def test_run_dir_of_another_config_is_refused(case, reference):
    with pytest.raises(ValueError, match="holds run"):
        train(cfg_(case, seed=7), reference)


def test_test_run(case, reference, tmp_path):
    from repro.experiments.cache import index_rows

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
    shutil.copytree(reference, tmp_path / "runs" / reference.name)
    (row,) = index_rows(tmp_path)
    assert (row["algo"], row["variant"], row["status"]) == (case[0], case[1], "complete")


def test_curriculum_starts_from_the_parents_weights(case, reference, tmp_path):
    # Easy -> Medium, but standard MAPPO's critic is sized by the density's vehicle count: one mode
    mode = "easy" if case == ("mappo", "standard") else "medium"
    child = cfg_(case, mode=mode, episodes=2, eval_every=2, init_from=str(reference))
    start = learner_class(case)(child).net.state_dict()
    final = torch.load(reference / runs.MODEL, weights_only=True)
    assert start.keys() == final.keys() and all(torch.equal(start[k], final[k]) for k in final)
    out = train(child, tmp_path / runs.run_id(child))
    assert runs.is_trained(out) and out.name.endswith(runs.config_hash(child))
    assert runs.read_manifest(out)["name"].endswith("-cur")


def test_curriculum_parent_must_be_a_finished_run_of_the_same_algorithm(case, reference, tmp_path):
    name, variant = case
    with pytest.raises(ValueError, match="no such run directory"):
        train(cfg_(case, init_from=str(tmp_path / "nope")), tmp_path / "a")
    unfinished = tmp_path / "unfinished"
    train(cfg_(case, episodes=4, eval_every=2), unfinished, stop_after=2)
    with pytest.raises(ValueError, match="not a complete run"):
        train(cfg_(case, init_from=str(unfinished)), tmp_path / "b")
    with pytest.raises(ValueError, match="not a trained run"):
        evaluate.test_run(unfinished, progress=False)
    other_algo = "maa2c" if name == "ma2c" else "ma2c"
    other = train(case_config((other_algo, None), episodes=2, eval_every=2), tmp_path / other_algo)
    weights = algorithms.get(name).label
    with pytest.raises(ValueError, match=f"parent algo '{other_algo}' has no {weights} weights"):
        train(cfg_(case, init_from=str(other)), tmp_path / "c")
    if variant is not None:  # the other variant's run (MAPPO: its critic differs)
        (other_variant,) = set(VARIANTS) - {variant}
        with pytest.raises(ValueError, match=f"a {variant} {ALGORITHMS[name].label} run, this run is {other_variant}"):
            train(case_config((name, other_variant), init_from=str(reference)), tmp_path / "d")


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_cli_trains_and_evaluates(case, tmp_path, capsys):
    name, variant = case
    d = tmp_path / "run"
    algo = ["--algo", name] + ([] if variant is None else ["--variant", variant])
    assert main(["train", *algo, "--mode", "easy", "--episodes", "2", "--eval-every", "2", "--run-dir", str(d)]) == 0
    assert runs.read_manifest(d)["config"]["algo"] == name
    assert main(["eval", str(d), "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["episodes"] == 30
    foreign = "clip_eps" if name != "mappo" else "momentum"  # a field of another algorithm's config only
    assert foreign not in {f.name for f in dataclasses.fields(CONFIGS[name])}
    assert main(["train", *algo, f"--{foreign.replace('_', '-')}", "0.1", "--episodes", "1"]) == 2
    assert f"does not apply to --algo {name}" in capsys.readouterr().err
