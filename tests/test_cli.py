"""The CLI: exit codes (0 success, 1 a failed check, 2 bad input or a damaged file, 130 interrupted), every
error on one line naming the problem and the fix, the data directory found from anywhere."""

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import repro
from repro import paths, runs
from repro.cli import main

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
CACHED = DATA / "runs" / "ma2c-medium-local-wc200-s2000-42d62c9d"  # a Table I run (w_c = 200, seed 2000)


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(code, err, needle, exit_code=2):
    lines = err.strip().splitlines()
    assert code == exit_code and len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], err
    return lines[0]


@pytest.mark.parametrize(("argv", "needle"), [
    (["bogus"], "No such command"),
    (["train", "--algo", "nope", "--episodes", "1"], "unknown algo"),
    (["train", "--mode", "xx", "--episodes", "1"], "unknown mode"),
    (["train", "--tn", "0", "--episodes", "1"], "tn"),
    (["train", "--episodes", "many"], "--episodes"),
    (["train", "--wc", "-5", "--episodes", "1"], "--wc must be >= 0"),
    (["figure", "99"], "unknown artifact"),
    (["table", "7"], "unknown artifact"),
    (["train", "--lanes", "3", "--episodes", "1"], "lanes must be 1 or 2"),
    (["train", "--algo", "mappo", "--lanes", "2", "--episodes", "1"], "does not apply"),
    (["check", "--suggest", "fig8"], "is a figure"),
    (["check", "--suggest", "table9"], "unknown artifact"),
    (["check", "--rerun", "--jobs", "0"], "--jobs"),
    (["sweep", "fig8", "--jobs", "0"], "--jobs"),
    (["sweep", "fig8", "--jobs", "-3"], "--jobs"),
    (["rollout", "--policy", "clever"], "unknown policy"),
    (["rollout", "--lanes", "3"], "lanes must be 1 or 2"),
    (["rollout", "--out", "no/such/dir/ep.csv"], "directory no/such/dir does not exist"),
    (["eval", "no/such/run"], "not a run directory"),
    (["eval", str(DATA / "runs" / "none"), "--tn", "x"], "Invalid value for '--tn'"),  # parsed first
    (["eval", str(CACHED), "--tn", "x"], "Invalid value for '--tn': takes an integer 1 to 14"),
    (["eval", str(CACHED), "--supervisor-mode", "legacy"], "--supervisor-mode needs --tn"),
    (["eval", str(CACHED), "--tn", "8", "--supervisor-mode", "x"], "--supervisor-mode takes paper or legacy"),
    (["bench", "train", "--tns", "x"], "Invalid value for '--tns': takes an integer 1 to 14"),
    (["bench", "sim", "--episodes", "0"], "--episodes"),
    (["bench", "supervisor", "--states", "0"], "--states"),
    (["compare", "--data-dir", "no/such/data"], "no data directory no/such/data"),
    (["check", "--data-dir", "no/such/data"], "no data directory no/such/data"),
    (["figure", "9", "--data-dir", "no/such/data"], "no data directory no/such/data"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, needle):
    one_line_error(*run(capsys, *argv)[::2], needle)


def test_a_file_where_a_directory_belongs_and_back(capsys, tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    for argv, needle in [(["train", "--episodes", "1", "--run-dir", f], f"--run-dir {f} is a file"),
                         (["figure", "9", "--out", f], f"--out {f} is a file"),
                         (["table", "1", "--out", f], f"--out {f} is a file"),
                         (["sweep", "fig9", "--data-dir", f], f"--data-dir {f} is a file"),
                         (["eval", f], f"{f} is not a run directory (a file)"),
                         (["compare", "--out", tmp_path], f"--out {tmp_path} is a directory"),
                         (["rollout", "--out", tmp_path], f"--out {tmp_path} is a directory"),
                         (["train", "--episodes", "1", "--run-dir", tmp_path / "a" / "b"], "does not exist")]:
        one_line_error(*run(capsys, *argv)[::2], needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]  # nothing was created


def test_missing_parent_run_is_one_line(capsys, tmp_path):
    code, _, err = run(capsys, "train", "--mode", "hard", "--episodes", "1", "--init-from",
                       str(tmp_path / "absent"), "--run-dir", str(tmp_path / "run"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "absent" in err


def test_no_arguments_prints_help(capsys):
    code, out, _ = run(capsys)
    assert code == 0 and "train" in out and "sweep" in out and "figure" in out


def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.strip() == f"repro {repro.__version__}"


@pytest.mark.parametrize(("argv", "needles"), [
    (["train"], ["easy, medium or hard", "local (regional", "global", "fast (numba) or highway", "ma2c (MA2C) (the",
                 "maa2c (MAA2C), mappo (MAPPO), maacktr (MAACKTR)", "proposed", "executed",
                 "1 (the paper's main scenario) or 2",
                 "an integer 1 to 14 (the longest horizon the supervisor supports)", "a number >= 0"]),
    (["sweep"], ["full (20,000 episodes) or smoke", "local (process pool) or ray", "ma2c, maa2c, mappo, maacktr, mpc",
                 "an integer >= 1", "or all: fig1, fig5, fig7, fig3, fig2, fig4, fig6, fig8, table1, fig9"]),
    (["figure"], ["full or smoke", "'list'", "fig3, fig2, fig4, fig6, fig8, fig9, fig10"]),
    (["table"], ["full or smoke",
                  "table1, table2, table3, tableS1, tableS2, tableS3, tableS4, tableS5, tableS6, leaderboard, claims"]),
    (["check"], ["(table1, table2, table3, tableS1, tableS2, tableS3, tableS4, tableS5, tableS6, leaderboard, claims)",
                 "an integer >= 1"]),
    (["eval"], ["an integer 1 to 14 (the longest horizon the supervisor supports), or 'none'"]),
    (["rollout"], ["fast or highway", "easy, medium or hard", "an integer 1 to 14 (the longest horizon",
                   "idle, random (uniform over valid actions), or a run directory",
                   "1 (the paper's main scenario) or 2"]),
])
def test_help_lists_the_allowed_values(capsys, argv, needles):
    code, out, _ = run(capsys, *argv, "--help")
    text = " ".join(out.split())
    assert code == 0 and all(n in text for n in needles), [n for n in needles if n not in text]


def test_figure_3_is_drawn(capsys, tmp_path):
    code, out, _ = run(capsys, "figure", "3", "--out", str(tmp_path))
    assert code == 0
    assert {p.name for p in tmp_path.iterdir()} == {"fig03.png", "fig03.pdf", "fig03.csv"}


def test_rollout_on_two_through_lanes(capsys, tmp_path):
    out = tmp_path / "ep.csv"
    code, _, _ = run(capsys, "rollout", "--backend", "fast", "--mode", "easy", "--lanes", "2", "--policy", "random",
                     "--out", str(out))
    import csv

    lanes = {row["lane"] for row in csv.DictReader(out.open())}
    assert code == 0 and "a-b-1" in lanes, sorted(lanes)  # the second through lane exists on this road only


# --- the data directory -----------------------------------------------------------------------------------
def test_the_checkouts_data_is_found_from_any_directory(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(paths.ENV_DATA_DIR, raising=False)
    assert paths.data_dir() == DATA
    code, out, _ = run(capsys, "table", "1", "--out", tmp_path / "o")
    committed = (ROOT / "paper_figures" / "table1.csv").read_text()
    assert code == 0 and (tmp_path / "o" / "table1.csv").read_text() == committed


def test_without_a_checkout_a_command_says_where_to_point_it(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(paths.ENV_DATA_DIR, raising=False)
    monkeypatch.setattr(paths, "checkout", lambda: None)
    for argv in (["figure", "9"], ["table", "2"], ["compare"], ["check"], ["figure", "list"]):
        line = one_line_error(*run(capsys, *argv)[::2], "no data directory")
        assert "--data-dir" in line and paths.ENV_DATA_DIR in line and "sweep" not in line
    monkeypatch.setenv(paths.ENV_DATA_DIR, str(DATA))  # the environment variable points it
    code, out, _ = run(capsys, "figure", "list")
    assert code == 0 and "complete" in out


def test_a_directory_without_a_run_cache_is_named(capsys, tmp_path):
    line = one_line_error(*run(capsys, "figure", "9", "--data-dir", tmp_path)[::2], f"{tmp_path} holds no run cache")
    assert "sweep" not in line


def test_every_make_them_with_hint_repeats_the_data_dir(capsys, tmp_path, monkeypatch):
    (tmp_path / "runs").mkdir()
    line = one_line_error(*run(capsys, "figure", "11", "--data-dir", tmp_path, "--out", tmp_path / "o")[::2],
                          "make them with: ")
    assert line.endswith(f"make them with: repro sweep fig11 --data-dir {tmp_path}")
    line = one_line_error(*run(capsys, "table", "1", "--budget", "smoke", "--data-dir", tmp_path, "--out",
                               tmp_path / "o")[::2], "make them with: ")
    assert line.endswith(f"make them with: repro sweep table1 --budget smoke --data-dir {tmp_path}")
    monkeypatch.setenv(paths.ENV_DATA_DIR, str(tmp_path))  # the default data directory: nothing to repeat
    line = one_line_error(*run(capsys, "figure", "11", "--out", tmp_path / "o")[::2], "make them with: ")
    assert line.endswith("make them with: repro sweep fig11")


# --- exit code 1: checks that fail --------------------------------------------------------------------------
BOUND = '[[bound]]\nartifact = "table1"\nmode = "medium"\nmethod = "w_c=200"\nmetric = "{metric}"\n{limits}\n\n'


def small_cache(tmp_path) -> Path:
    """A copy of one cached Table I run, with bands on its cell: speed holds, collision rate <= -1 never."""
    data = tmp_path / "data"
    shutil.copytree(CACHED, data / "runs" / CACHED.name)
    (data / "tolerances.toml").write_text(BOUND.format(metric="avg_speed", limits="min = 0.0\nmax = 100.0"))
    return data


def test_check_exits_1_when_a_band_is_violated(capsys, tmp_path):
    data = small_cache(tmp_path)
    code, out, err = run(capsys, "check", "--data-dir", data)
    assert (code, out.strip(), err) == (0, "1 bounds hold, 0 violated", "")
    with open(data / "tolerances.toml", "a") as f:
        f.write(BOUND.format(metric="collision_rate", limits="max = -1.0"))
    code, out, err = run(capsys, "check", "--data-dir", data)
    assert code == 1 and out.strip() == "1 bounds hold, 1 violated"
    assert err.strip() == "outside: table1 medium w_c=200 collision_rate: 0 > max -1"


def test_check_rerun_retests_the_cache_and_exits_1_on_a_difference(capsys, tmp_path):
    data = small_cache(tmp_path)
    code, out, err = run(capsys, "check", "--data-dir", data, "--rerun")
    assert code == 0, err
    assert out.splitlines()[-2:] == ["re-tested 1 runs with the current code: 1 equal to the cache, 0 differ",
                                     "1 bounds hold, 0 violated"]
    test_csv = data / "runs" / CACHED.name / "test.csv"
    lines = test_csv.read_text().splitlines()
    cells = lines[1].split(",")
    cells[2] = "1.0"  # seed 0's return
    test_csv.write_text("\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")
    before = test_csv.read_text()
    code, out, err = run(capsys, "check", "--data-dir", data, "--rerun")
    assert code == 1 and "1 equal to the cache" not in out and "0 equal to the cache, 1 differ" in out
    assert err.strip().startswith(f"differs: {CACHED.name}: seed 0 return: ") and err.strip().endswith("!= cached 1.0")
    assert test_csv.read_text() == before  # the cache is never written


def test_check_passes_on_the_committed_cache(capsys, monkeypatch, tmp_path):
    assert (DATA / "tolerances.toml").is_file(), "committed data/tolerances.toml is missing"
    monkeypatch.chdir(tmp_path)  # found from the checkout, wherever the command runs
    code, out, err = run(capsys, "check")
    assert code == 0 and out.strip().endswith(" 0 violated"), err


def test_a_sweep_with_a_failed_run_exits_1(capsys, tmp_path, monkeypatch):
    from repro.experiments import sweep

    from helpers.fake_trainer import FakeTrainer

    monkeypatch.setattr(sweep, "Trainer", lambda: FakeTrainer(fail={"ma2c-hard-local-wc200-s0"}))
    code, _, err = run(capsys, "sweep", "fig9", "--budget", "smoke", "--jobs", "1", "--data-dir", tmp_path)
    assert code == 1 and "1 failed" in err
    monkeypatch.setattr(sweep, "Trainer", FakeTrainer)
    code, _, err = run(capsys, "sweep", "fig9", "--budget", "smoke", "--jobs", "1", "--data-dir", tmp_path)
    assert code == 0 and " failed" not in err


# --- runs: cached results, damaged files, resume ---------------------------------------------------------------
TINY = ["--mode", "easy", "--episodes", "4", "--eval-every", "2"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A trained, tested 4-episode run."""
    d = tmp_path_factory.mktemp("tiny") / "run"
    assert main(["train", *TINY, "--run-dir", str(d)]) == 0
    assert main(["eval", str(d), "--no-progress"]) == 0
    return d


def test_eval_says_when_it_returns_the_cached_result(capsys, tiny_run):
    code, out, err = run(capsys, "eval", tiny_run, "--no-progress")
    assert code == 0 and err.strip() == f"cached result: {tiny_run / 'test.json'} (--force re-tests)"
    assert json.loads(out) == json.loads((tiny_run / "test.json").read_text())
    (tiny_run / "test.json").write_text('{"stale": true}')  # --force re-tests and rewrites it
    code, out, err = run(capsys, "eval", tiny_run, "--no-progress", "--force")
    assert code == 0 and err == "" and json.loads(out)["episodes"] == 30
    assert json.loads((tiny_run / "test.json").read_text()) == json.loads(out)


def test_train_says_already_complete(capsys, tiny_run):
    code, out, _ = run(capsys, "train", *TINY, "--run-dir", tiny_run)
    assert code == 0 and out.strip() == f"already complete: {tiny_run} (4 episodes); nothing to train"


@pytest.mark.parametrize(("name", "content", "problem", "fix"), [
    ("model.pt", b"garbage", "truncated, or not a PyTorch weights file", "train the run again"),
    ("model.pt", "truncate", "truncated, or not a PyTorch weights file", "train the run again"),
    ("manifest.json", b'{"run_id": ', "not valid JSON", "delete the run directory"),
    ("manifest.json", b"[]", "not a JSON object", "delete the run directory"),
    ("test.json", b"{", "not valid JSON", "repro eval --force"),
])
def test_a_damaged_run_file_is_one_line_naming_it_and_the_fix(capsys, tiny_run, tmp_path, name, content, problem,
                                                              fix):
    d = tmp_path / "run"
    shutil.copytree(tiny_run, d)
    f = d / name
    f.write_bytes(f.read_bytes()[:500] if content == "truncate" else content)
    line = one_line_error(*run(capsys, "eval", d, "--no-progress")[::2], f"{f} is unreadable ({problem}")
    assert fix in line


def test_train_resumes_says_from_where_and_refuses_a_damaged_checkpoint(capsys, tmp_path):
    from repro.algos.config import TrainConfig
    from repro.algos.ma2c import train

    d = train(TrainConfig(mode="easy", episodes=4, eval_every=2), tmp_path / "run", progress=False, stop_after=2)
    ckpt = d / runs.CHECKPOINT
    good = ckpt.read_bytes()
    ckpt.write_bytes(good[: len(good) // 2])
    one_line_error(*run(capsys, "train", *TINY, "--run-dir", d)[::2],
                   f"{ckpt} is unreadable (truncated, or not a PyTorch weights file): delete it to restart the run "
                   "from episode 0")
    ckpt.write_bytes(good)
    code, out, err = run(capsys, "train", *TINY, "--run-dir", d)
    assert code == 0 and f"resuming {d} from episode 2 (checkpoint.pt)" in err
    assert out.strip().splitlines()[-1] == f"trained: {d}"  # after the progress bar
    assert [s["from_episode"] for s in runs.read_manifest(d)["segments"]] == [0, 2]


def test_a_run_being_trained_is_locked(capsys, tmp_path):
    d = tmp_path / "run"
    d.mkdir()
    with runs.training_lock(d):
        one_line_error(*run(capsys, "train", *TINY, "--run-dir", d)[::2],
                       f"{d} is being trained by another process (pid {os.getpid()})")


# --- exit code 130: interrupted ---------------------------------------------------------------------------------
def test_ctrl_c_in_train_says_what_was_saved(capsys, tmp_path, monkeypatch):
    from repro.algos import ma2c
    from repro.algos.config import TrainConfig

    d = ma2c.train(TrainConfig(mode="easy", episodes=6, eval_every=2), tmp_path / "run", progress=False, stop_after=2)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ma2c, "train", interrupted)
    code, _, err = run(capsys, "train", "--mode", "easy", "--episodes", "6", "--eval-every", "2", "--run-dir", d)
    assert code == 130 and err.strip() == (f"interrupted: {d} keeps its checkpoint at episode 2 of 6; the same "
                                           "command resumes from there")
    code, _, err = run(capsys, "train", "--mode", "easy", "--episodes", "6", "--run-dir", tmp_path / "new")
    assert code == 130 and err.strip() == (f"interrupted: nothing saved before the first checkpoint of "
                                           f"{tmp_path / 'new'}; the same command starts it over")


def test_ctrl_c_elsewhere_is_130_and_one_line(capsys, tmp_path, monkeypatch):
    from repro import figures
    from repro.experiments import sweep

    from helpers.fake_trainer import FakeTrainer

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(figures, "table", interrupted)
    code, _, err = run(capsys, "table", "1", "--out", tmp_path)
    assert code == 130 and err.strip() == "interrupted: nothing is half-written (every file is written atomically)"

    started = []

    class Interrupting(FakeTrainer):  # Ctrl-C during the second run
        def run(self, spec, data_dir, record_episode=False, power=False):
            started.append(spec)
            if len(started) == 2:
                raise KeyboardInterrupt
            return super().run(spec, data_dir, record_episode, power)

    monkeypatch.setattr(sweep, "Trainer", Interrupting)
    code, _, err = run(capsys, "sweep", "fig9", "--budget", "smoke", "--jobs", "1", "--data-dir", tmp_path / "d")
    assert code == 130 and err.strip().splitlines()[-1] == (
        f"interrupted: 1 of 9 runs complete in {tmp_path / 'd'} (INDEX.csv rewritten); the same command resumes the "
        "others from their last checkpoints")
    assert (tmp_path / "d" / "INDEX.csv").read_text().count("\n") == 2  # header + the finished run


def _interrupt(proc, until, timeout=300.0):
    """Wait for ``until()`` (or the process's end), then Ctrl-C its process group as a terminal would."""
    t0 = time.monotonic()
    while not until() and proc.poll() is None and time.monotonic() - t0 < timeout:
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err


def _cli(*argv, **kw):
    # tests/ on the path as pytest puts it there (pyproject): a script may import the test helpers
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")]), "OMP_NUM_THREADS": "1"}
    # SIGINT back to its default in the child: a shell starts background jobs (e.g. `pytest &`) with SIGINT
    # ignored, which the child would inherit, and Python installs its Ctrl-C handler only when it is not ignored
    return subprocess.Popen([sys.executable, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=env, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL), **kw)


def test_a_real_ctrl_c_in_train_keeps_the_checkpoint(tmp_path):
    d = tmp_path / "run"
    proc = _cli("-m", "repro.cli", "train", "--mode", "easy", "--episodes", "100000", "--eval-every", "2",
                "--run-dir", str(d))
    code, err = _interrupt(proc, lambda: ((runs.read_manifest(d) or {}).get("episodes_done") or 0) >= 2)
    import torch

    done = torch.load(d / runs.CHECKPOINT, weights_only=True)["episodes_done"]
    assert code == 130 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == (f"interrupted: {d} keeps its checkpoint at episode {done} of 100000; the "
                                            "same command resumes from there")
    assert not (d / runs.LOCK).exists()


SLOW_SWEEP = '''
import sys, time
from pathlib import Path
from repro.experiments import sweep
from helpers.fake_trainer import FakeTrainer


class SlowTrainer(FakeTrainer):
    def run(self, spec, data_dir, record_episode=False, power=False):
        with open(self.calls, "a") as f:
            f.write(spec.name + "\\n")
        time.sleep(3600)
        return super().run(spec, data_dir, record_episode, power)


if __name__ == "__main__":
    sweep.Trainer = lambda: SlowTrainer(calls=Path(sys.argv[1]))
    from repro.cli import main
    sys.exit(main(sys.argv[2:]))
'''


def test_a_real_ctrl_c_stops_a_parallel_sweep_at_once(tmp_path):
    """The workers' runs would sleep for an hour: Ctrl-C stops them (their runs resume from checkpoints) instead
    of awaiting them, with one message and no traceback from each worker."""
    script, calls = tmp_path / "slow_sweep.py", tmp_path / "calls.txt"
    script.write_text(SLOW_SWEEP)
    proc = _cli(str(script), str(calls), "sweep", "fig9", "--budget", "smoke", "--jobs", "2", "--data-dir",
                str(tmp_path / "d"))
    try:
        code, err = _interrupt(proc, lambda: calls.is_file() and len(calls.read_text().split()) == 2, timeout=120)
        assert code == 130 and "Traceback" not in err, err
        assert err.strip().splitlines()[-1].startswith(f"interrupted: 0 of 9 runs complete in {tmp_path / 'd'}")
        for _ in range(50):  # no worker outlives the sweep
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.2)
        else:
            pytest.fail("a worker of the interrupted sweep is still running")
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


@pytest.mark.parametrize("policy", ["idle", "random"])
def test_rollout_video_works_with_the_scripted_policies(capsys, tmp_path, policy):
    """`rollout --video` with idle / random (it once handed the policy's name to the video as the actor); the CSV
    and the video play the same episode."""
    gif, out = tmp_path / "ep.gif", tmp_path / "ep.csv"
    code, stdout, err = run(capsys, "rollout", "--backend", "fast", "--mode", "easy", "--policy", policy, "--seed", 3,
                            "--video", gif, "--out", out)
    assert code == 0, err
    steps = int(stdout.split(" policy steps")[0].rsplit(" ", 1)[1])
    assert gif.stat().st_size > 0 and steps == int(out.read_text().splitlines()[-1].split(",")[0])


def test_cache_orphans_lists_and_deletes_only_with_delete(capsys, tmp_path):
    from repro.experiments import registry

    from helpers.fake_trainer import fake_cache

    fake_cache(tmp_path, ["fig1"], budget="full")
    fake_cache(tmp_path, ["fig1"], budget="smoke")
    smoke = {s.run_id for s in registry.topological(s.with_budget("smoke") for s in registry.get("fig1").specs())}
    before = sorted(d.name for d in (tmp_path / "runs").iterdir())
    code, out, _ = run(capsys, "cache", "orphans", "--data-dir", tmp_path)
    lines = out.strip().splitlines()
    assert code == 0 and {line.split()[-1] for line in lines[:-1]} == smoke
    assert lines[-1].startswith(f"{len(smoke)} run directories of {tmp_path / 'runs'} declared by no artifact, ")
    assert sorted(d.name for d in (tmp_path / "runs").iterdir()) == before  # listing deletes nothing
    code, out, _ = run(capsys, "cache", "orphans", "--delete", "--data-dir", tmp_path)
    lines = out.strip().splitlines()
    assert code == 0 and {line.split()[1] for line in lines[:-1]} == {str(tmp_path / "runs" / r) for r in smoke}
    assert lines[-1].startswith(f"{len(smoke)} run directories deleted, ")
    assert sorted(d.name for d in (tmp_path / "runs").iterdir()) == sorted(set(before) - smoke)
    code, out, _ = run(capsys, "cache", "orphans", "--data-dir", tmp_path)
    assert code == 0 and out.strip() == f"0 run directories of {tmp_path / 'runs'} declared by no artifact, 0.0 kB"


def test_leaderboard_lists_the_methods_and_writes_its_csv(tmp_path, capsys):
    from helpers.fake_trainer import fake_cache

    fake_cache(tmp_path, ["leaderboard"], budget="full")
    out = tmp_path / "board.csv"
    code, text, _ = run(capsys, "leaderboard", "--mode", "hard", "--data-dir", str(tmp_path), "--out", str(out))
    assert code == 0 and "bs +" in text and "MAPPO" in text
    import pandas as pd

    assert pd.read_csv(out).method.iloc[0] == "bs + T_n=8"
    code, _, err = run(capsys, "leaderboard", "--mode", "jam", "--data-dir", str(tmp_path))
    one_line_error(code, err, "'--mode'")
    code, _, err = run(capsys, "leaderboard", "--test-set", "all", "--data-dir", str(tmp_path))
    one_line_error(code, err, "'--test-set'")
