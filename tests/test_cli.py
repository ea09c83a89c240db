"""The CLI: bad input ends with exit code 2 and one line naming the problem; good input works."""

from pathlib import Path

import pytest

from repro.cli import main

ROOT = Path(__file__).resolve().parents[1]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(("argv", "needle"), [
    (["bogus"], "No such command"),
    (["train", "--algo", "nope", "--episodes", "1"], "unknown algo"),
    (["train", "--mode", "xx", "--episodes", "1"], "unknown mode"),
    (["train", "--tn", "0", "--episodes", "1"], "tn"),
    (["train", "--episodes", "many"], "--episodes"),
    (["figure", "99"], "unknown artifact"),
    (["table", "7"], "unknown artifact"),
    (["train", "--lanes", "3", "--episodes", "1"], "lanes must be 1 or 2"),
    (["train", "--algo", "mappo", "--lanes", "2", "--episodes", "1"], "does not apply"),
    (["check", "--suggest", "fig8"], "is a figure"),
    (["check", "--suggest", "table9"], "unknown artifact"),
    (["rollout", "--policy", "clever"], "unknown policy"),
    (["rollout", "--lanes", "3"], "lanes=3"),
    (["eval", "no/such/run"], "not a run directory"),
    (["eval", str(ROOT / "data" / "runs" / "none"), "--tn", "x"], "not a run directory"),
    (["bench", "train", "--tns", "x"], "cannot parse"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], err


def test_missing_parent_run_is_one_line(capsys, tmp_path):
    code, _, err = run(capsys, "train", "--mode", "hard", "--episodes", "1", "--init-from",
                       str(tmp_path / "absent"), "--run-dir", str(tmp_path / "run"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "absent" in err


def test_figure_with_missing_runs_names_the_sweep_command(capsys, tmp_path):
    code, _, err = run(capsys, "figure", "11", "--data-dir", str(tmp_path), "--out", str(tmp_path / "o"))
    assert code == 2 and "repro sweep" in err and len(err.strip().splitlines()) == 1


def test_no_arguments_prints_help(capsys):
    code, out, _ = run(capsys)
    assert code == 0 and "train" in out and "sweep" in out and "figure" in out


def test_figure_3_is_drawn(capsys, tmp_path):
    code, out, _ = run(capsys, "figure", "3", "--out", str(tmp_path))
    assert code == 0
    assert {p.name for p in tmp_path.iterdir()} == {"fig03.png", "fig03.pdf", "fig03.csv"}


def test_check_passes_on_the_committed_cache(capsys, monkeypatch):
    if not (ROOT / "data" / "tolerances.toml").exists():
        pytest.skip("no tolerances committed")
    monkeypatch.chdir(ROOT)
    code, out, _ = run(capsys, "check")
    assert code == 0 and "0 violated" in out


def test_rollout_on_two_through_lanes(capsys, tmp_path):
    out = tmp_path / "ep.csv"
    code, _, _ = run(capsys, "rollout", "--backend", "fast", "--mode", "easy", "--lanes", "2", "--policy", "random",
                     "--out", str(out))
    import csv

    lanes = {row["lane"] for row in csv.DictReader(out.open())}
    assert code == 0 and "a-b-1" in lanes, sorted(lanes)  # the second through lane exists on this road only
