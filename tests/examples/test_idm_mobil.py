"""The worked plugin examples/idm_mobil (``pip install -e examples/idm_mobil``; tox -e plugin): an algorithm that
``repro`` knows only through its ``repro.algorithms`` entry point is trained, tested, swept and listed like any
other, and nothing in repro/ names it."""

import json
import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.plugin
pytest.importorskip("repro_idm_mobil", reason="the example plugin is not installed (pip install -e examples/idm_mobil)")

from repro import algorithms, runs  # noqa: E402
from repro.cli import main  # noqa: E402
from repro.experiments import cache  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def test_nothing_in_the_package_names_it():
    named = re.compile(r"idm[-_ ]?mobil", re.IGNORECASE)  # its names (IDM + MOBIL, the HDVs' rules, is no name)
    hits = [f"{p}:{i}" for p in sorted((ROOT / "repro").rglob("*")) if p.is_file() and p.suffix in (".py", ".md", "")
            for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1) if named.search(line)]
    assert hits == []


def test_its_row_comes_from_the_entry_point():
    row = algorithms.get("idm-mobil")
    assert row.learns and row.deterministic and not row.supervised and row.benchmark is None
    assert row.test_entry() is not None and row.policy_entry() is None  # it drives the CAVs from the env's state


def test_train_eval_sweep_and_the_index(tmp_path, capsys):
    run_dir = tmp_path / "run"
    assert main(["train", "--algo", "idm-mobil", "--mode", "easy", "--episodes", "20", "--eval-every", "10",
                 "--run-dir", str(run_dir)]) == 0
    assert runs.is_trained(run_dir) and runs.validate_run(run_dir) == []
    capsys.readouterr()
    assert main(["eval", str(run_dir), "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == 30 and summary["run_id"] == runs.read_manifest(run_dir)["run_id"]
    assert runs.is_complete(run_dir)
    evals = runs.read_run_csv(run_dir, runs.EVALS_CSV)
    assert len(evals) == 2 * 3 and evals["return"].nunique() == 3  # a fixed controller: the same 3 episodes twice

    # trained at 20 episodes, not the declared budget: the leaderboard lists the runs it has
    from repro.experiments.leaderboard import leaderboard_frame

    board = tmp_path / "board"
    (board / "runs").mkdir(parents=True)
    (board / "runs" / run_dir.name).symlink_to(run_dir, target_is_directory=True)
    row = leaderboard_frame(board, "easy", n_boot=100).set_index("algo").loc["idm-mobil"]
    assert row.n_seeds == 1 and row.n_episodes == 30 and row.collision_rate == summary["collision_rate"]["mean"]

    data = tmp_path / "data"
    data.mkdir()
    assert main(["sweep", "leaderboard", "--budget", "smoke", "--algo", "idm-mobil", "--data-dir", str(data),
                 "--jobs", "1"]) == 0
    rows = [r for r in cache.index_rows(data) if r["algo"] == "idm-mobil"]
    assert sorted(r["mode"] for r in rows) == ["easy", "hard", "medium"]  # one deterministic run per mode
    assert all(r["status"] == runs.RunStatus.COMPLETE and r["collision_rate"] is not None for r in rows)
    assert "idm-mobil" in (data / cache.INDEX).read_text()
