"""The run contract (repro.runs): run ids, config hashes, atomic writes, run-directory status, the record."""

import dataclasses
import gzip
import io
import json
import os

import pytest

from repro import runs
from repro.algos.config import MPCConfig, TrainConfig
from repro.errors import DamagedFileError
from repro.runs import RunRecord, RunStatus


def test_run_name_is_readable():
    assert runs.run_name(TrainConfig(mode="hard", tn=8)) == "ma2c-hard-local-wc200-tn8-store-proposed-s0"
    assert runs.run_name(TrainConfig(mode="hard", tn=8, stored_action="executed")) == "ma2c-hard-local-wc200-tn8-s0"
    assert runs.run_name(TrainConfig(mode="medium", reward="global", w_c=0.5, seed=2021)) == \
        "ma2c-medium-global-wc0.5-s2021"
    child = TrainConfig(init_from="/x/y/ma2c-medium-local-wc200-tn8-s0-0123abcd")
    assert runs.run_name(child) == "ma2c-hard-local-wc200-s0-cur"


def test_config_hash_covers_every_field():
    base = TrainConfig()
    h = runs.config_hash(base)
    assert len(h) == 8 and int(h, 16) >= 0
    assert runs.config_hash(TrainConfig()) == h
    changes = {"mode": "easy", "seed": 1, "reward": "global", "w_c": 100.0, "tn": 8, "episodes": 10,
               "init_from": "p", "backend": "highway", "eval_every": 100, "eval_episodes": 2, "lr": 1e-3,
               "rms_alpha": 0.9, "rms_eps": 1e-8, "grad_clip": 1.0, "gamma": 0.9, "reward_scale": 1.0,
               "entropy_coef": 0.0, "value_coef": 0.5, "stored_action": "executed", "supervisor_mode": "legacy",
               "lanes": 2, "w_l": 1.0}
    assert set(changes) | {"algo"} == {f.name for f in dataclasses.fields(TrainConfig)}
    for name, value in changes.items():
        if name in ("stored_action", "supervisor_mode"):  # moot without a supervisor (not hashed)
            sup = dataclasses.replace(base, tn=8)
            assert runs.config_hash(dataclasses.replace(sup, **{name: value})) != runs.config_hash(sup)
            assert runs.config_hash(dataclasses.replace(base, **{name: value})) == h
            continue
        assert runs.config_hash(dataclasses.replace(base, **{name: value})) != h, name


def test_hash_depends_on_the_parent_run_id_not_on_where_it_lives():
    a = TrainConfig(init_from="/data/runs/ma2c-medium-local-wc200-s0-12345678")
    b = TrainConfig(init_from="elsewhere/ma2c-medium-local-wc200-s0-12345678/")
    c = TrainConfig(init_from="/data/runs/ma2c-medium-local-wc200-s0-87654321")
    assert runs.config_hash(a) == runs.config_hash(b) != runs.config_hash(c)
    assert runs.run_id(a) == f"{runs.run_name(a)}-{runs.config_hash(a)}"


def test_atomic_writes_leave_no_temp_files_and_gzip_is_reproducible(tmp_path):
    cols = {"a": [1, 2], "b": [0.1, 1 / 3], "c": [True, False]}
    p1 = runs.atomic_write_csv(tmp_path / "x.csv.gz", cols, ("a", "b", "c"))
    data1 = p1.read_bytes()
    p2 = runs.atomic_write_csv(tmp_path / "x.csv.gz", cols, ("a", "b", "c"))
    assert p2.read_bytes() == data1
    text = gzip.decompress(data1).decode()
    assert text.splitlines()[0] == "a,b,c" and "0.3333333333333333" in text
    runs.atomic_write_json(tmp_path / "m.json", {"k": 1})
    assert json.loads((tmp_path / "m.json").read_text()) == {"k": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json", "x.csv.gz"]


def test_failed_write_keeps_the_old_file(tmp_path):
    p = tmp_path / "f.json"
    runs.atomic_write_json(p, {"v": 1})
    with pytest.raises(TypeError):
        runs.atomic_write_json(p, {"v": object()})
    assert json.loads(p.read_text()) == {"v": 1}
    assert [q.name for q in tmp_path.iterdir()] == ["f.json"]


def test_status_helpers(tmp_path):
    d = tmp_path / "run"
    assert runs.read_manifest(d) is None and not runs.is_trained(d) and not runs.is_complete(d)
    m = runs.new_manifest(TrainConfig(episodes=5))
    assert set(m) >= {"run_id", "name", "config", "config_hash", "seed", "status", "versions", "git_sha",
                      "machine", "episodes_done", "wall_time_s", "steps_per_s", "created", "finished"}
    assert set(m["versions"]) == {"python", "torch", "numpy", "numba", "highway_env", "repro"}
    assert set(m["machine"]) == {"platform", "processor", "cpu_count"}
    runs.atomic_write_json(d / runs.MANIFEST, m)
    assert runs.read_manifest(d)["status"] == "running" and not runs.is_trained(d)
    m["status"] = "complete"
    runs.atomic_write_json(d / runs.MANIFEST, m)
    assert not runs.is_trained(d)  # no model.pt yet
    (d / runs.MODEL).write_bytes(b"x")
    assert runs.is_trained(d) and not runs.is_complete(d)
    (d / runs.TEST_JSON).write_text("{}")
    assert runs.is_complete(d)


def _statuses(d):
    """The status of ``d`` as each reader sees it: the trainer and sweep, the cache's record, INDEX.csv."""
    from repro.experiments.cache import index_rows

    record = RunRecord.read(d)
    rows = index_rows(d.parent.parent)
    return runs.run_status(d), RunStatus.NEW if record is None else record.status, \
        rows[0]["status"] if rows else RunStatus.NEW


def test_one_status_vocabulary_for_every_reader(tmp_path):
    d = tmp_path / "runs" / "r"
    assert _statuses(d) == (RunStatus.NEW,) * 3
    m = runs.new_manifest(TrainConfig(episodes=5))  # written when training starts
    runs.atomic_write_json(d / runs.MANIFEST, m)
    assert _statuses(d) == (RunStatus.RUNNING,) * 3 and m["status"] == "running"
    runs.atomic_write_json(d / runs.MANIFEST, m | {"status": RunStatus.COMPLETE})
    assert _statuses(d) == (RunStatus.RUNNING,) * 3  # finished, but its model is missing: not trained
    (d / runs.MODEL).write_bytes(b"x")
    assert _statuses(d) == (RunStatus.TRAINED,) * 3
    (d / runs.TEST_JSON).write_text("{}")
    assert _statuses(d) == (RunStatus.COMPLETE,) * 3
    assert [str(s) for s in RunStatus] == ["new", "running", "trained", "complete"]  # the words on disk and shown


def test_an_evaluation_only_run_is_trained_without_a_model(tmp_path):
    d = tmp_path / "runs" / "mpc"
    m = runs.new_manifest(MPCConfig(mode="easy"))
    runs.atomic_write_json(d / runs.MANIFEST, m | {"status": RunStatus.COMPLETE, "eval_only": True})
    assert _statuses(d) == (RunStatus.TRAINED,) * 3


def test_a_listing_skips_an_unreadable_manifest_the_trainer_names_it(tmp_path):
    (tmp_path / runs.MANIFEST).write_text("{\"run_id\": ")
    assert runs.peek_manifest(tmp_path) is None and RunRecord.read(tmp_path) is None
    with pytest.raises(DamagedFileError):
        runs.run_status(tmp_path)


def test_the_record_reads_the_run_files(tmp_path):
    cfg = TrainConfig(mode="easy", episodes=5, init_from="/elsewhere/runs/parent-0123abcd")
    runs.atomic_write_json(tmp_path / runs.MANIFEST, runs.new_manifest(cfg))
    r = RunRecord.read(tmp_path)
    assert r.run_id == runs.run_id(cfg) and r.config["mode"] == "easy" and r.parent_id == "parent-0123abcd"
    assert r.test_summary() is None and r.evals().empty and list(r.train_log(["episode"]).columns) == ["episode"]
    # a running run's evals.csv may be one checkpoint (eval_episodes rows) ahead of its manifest
    runs.atomic_write_csv(tmp_path / runs.EVALS_CSV, {c: [1] * cfg.eval_episodes for c in runs.EVAL_COLUMNS},
                          runs.EVAL_COLUMNS)
    runs.atomic_write_json(tmp_path / runs.TEST_JSON, {"episodes": 30})
    assert list(r.evals().columns) == list(runs.EVAL_COLUMNS) and r.test_summary() == {"episodes": 30}


@pytest.mark.parametrize("crash", ["write", "fsync", "replace"])
def test_a_crash_while_writing_leaves_the_old_file_and_no_partial_file(tmp_path, monkeypatch, crash):
    p = tmp_path / "INDEX.csv"
    runs.atomic_write_text(p, "old\n")

    def die(*args, **kwargs):
        raise KeyboardInterrupt  # the process is stopped (a crash: BaseException, not an Exception)

    if crash == "write":  # half the bytes reach the temp file, then the process dies
        class HalfWritten(io.FileIO):
            def write(self, data):
                super().write(data[: len(data) // 2])
                die()

        monkeypatch.setattr(os, "fdopen", lambda fd, mode: HalfWritten(fd, mode))
    else:
        monkeypatch.setattr(os, crash, die)
    with pytest.raises(KeyboardInterrupt):
        runs.atomic_write_text(p, "new content\n" * 100)
    monkeypatch.undo()
    assert p.read_text() == "old\n" and [q.name for q in tmp_path.iterdir()] == ["INDEX.csv"]


def test_the_written_bytes_are_synced_before_they_replace_the_file(tmp_path, monkeypatch):
    order = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (order.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace", lambda a, b: (order.append("replace"), real_replace(a, b))[1])
    runs.atomic_write_bytes(tmp_path / "m.json", b"{}")
    assert order == ["fsync", "replace"] and oct((tmp_path / "m.json").stat().st_mode & 0o777) == "0o644"


# --- damaged files, provenance, the training lock ----------------------------------------------------------
@pytest.mark.parametrize(("text", "problem"), [("{\"a\": ", "not valid JSON"), ("[1, 2]", "not a JSON object"),
                                               ('{"config": 3}', "not a JSON object"), ("\xff", "not valid JSON")])
def test_a_damaged_manifest_names_its_file_and_the_fix(tmp_path, text, problem):
    (tmp_path / runs.MANIFEST).write_text(text, encoding="latin-1")
    with pytest.raises(DamagedFileError) as e:
        runs.read_manifest(tmp_path)
    msg = str(e.value)
    assert msg.startswith(f"{tmp_path / runs.MANIFEST} is unreadable ({problem}") and "delete the run directory" in msg


@pytest.mark.parametrize("data", [b"", b"garbage", b"PK\x03\x04truncated"])
def test_unreadable_weights_name_the_file_and_the_fix(tmp_path, data):
    (tmp_path / runs.MODEL).write_bytes(data)
    with pytest.raises(DamagedFileError, match=r"model\.pt is unreadable \(truncated, or not a PyTorch weights "
                                                    r"file\): do this"):
        runs.torch_load(tmp_path / runs.MODEL, "do this")
    with pytest.raises(FileNotFoundError, match="missing: do this"):
        runs.torch_load(tmp_path / "absent.pt", "do this")


def test_each_training_segment_records_its_provenance(tmp_path):
    from repro.algos.ma2c import train

    cfg = TrainConfig(mode="easy", episodes=4, eval_every=2)
    assert [s["from_episode"] for s in runs.new_manifest(cfg)["segments"]] == [0]
    d = train(cfg, tmp_path / "run", progress=False, stop_after=2)
    train(cfg, d, progress=False)
    m = runs.read_manifest(d)
    assert [s["from_episode"] for s in m["segments"]] == [0, 2] and m["episodes_done"] == 4
    for s in m["segments"]:
        assert set(s) == {"from_episode", "started", "git_sha", "git_dirty", "versions"}
        assert (s["git_sha"], s["git_dirty"], s["versions"]) == (runs.git_sha(), runs.git_dirty(), runs.versions())
    assert m["git_sha"] == m["segments"][0]["git_sha"]  # the creation record stays as it was
    old = {k: v for k, v in m.items() if k != "segments"}  # a manifest from before segments: the list starts
    assert runs.begin_segment(old, 7)["segments"][0]["from_episode"] == 7


def test_git_dirty_tells_the_package_source_from_its_commit():
    import subprocess

    status = subprocess.run(["git", "status", "--porcelain", "--", "."], cwd=runs._PACKAGE_DIR, capture_output=True,
                            text=True)
    assert status.returncode == 0, "the tests run from a git checkout"
    assert runs.git_dirty() is bool(status.stdout.strip())


def test_a_run_directory_is_locked_while_training(tmp_path):
    from repro.algos.ma2c import train

    d = tmp_path / "run"
    d.mkdir()
    with runs.training_lock(d):
        assert (d / runs.LOCK).read_text().strip() == str(os.getpid())
        with pytest.raises(runs.RunLockedError, match=f"{d} is being trained by another process \\(pid "
                                                      f"{os.getpid()}\\)"):
            train(TrainConfig(mode="easy", episodes=2, eval_every=2), d, progress=False)
        with pytest.raises(runs.RunLockedError):  # a second lock (another open file) is refused too
            with runs.training_lock(d):
                pass
    assert not (d / runs.LOCK).exists()
    with runs.training_lock(d):  # free again
        pass
    assert runs.read_manifest(d) is None  # the refused training wrote nothing


def test_read_run_csv_rereads_a_file_rewritten_in_place(tmp_path):
    """The per-process memo of checked frames keys on the bytes: a file edited in place (same inode, same size,
    within the clock's tick) reads as its new content, and a damaged rewrite is caught, never served from memory."""
    run = tmp_path / "run"
    run.mkdir()
    path = run / runs.TEST_CSV
    header = ",".join(runs.TEST_COLUMNS)
    row = ",".join("1" for _ in runs.TEST_COLUMNS)
    path.write_text(f"{header}\n{row}\n")
    first = runs.read_run_csv(run, runs.TEST_CSV, manifest={})
    first.iloc[0, 0] = 99  # a reader's copy: changing it changes no other reader's frame
    assert int(runs.read_run_csv(run, runs.TEST_CSV, manifest={}).iloc[0, 0]) == 1
    path.write_text(f"{header}\n{row.replace('1', '2', 1)}\n")  # same length, same file
    assert int(runs.read_run_csv(run, runs.TEST_CSV, manifest={}).iloc[0, 0]) == 2
    path.write_text(f"{header}\n{row.replace('1', 'x', 1)}\n")
    with pytest.raises(runs.DamagedFileError, match="not a number"):
        runs.read_run_csv(run, runs.TEST_CSV, manifest={})
