"""repro.algorithms: the one table of algorithms, the interface the other layers reach an algorithm through."""

import dataclasses

import pytest

from repro import algorithms
from repro.algos import config
from repro.experiments import registry


@pytest.mark.parametrize("name", list(algorithms.ALGORITHMS))
def test_each_row_resolves_its_config_and_entry_points(name):
    a = algorithms.get(name)
    cls = a.config_class()
    assert cls.ALGO == name and cls is config.config_class(name)
    assert callable(a.train_entry())
    assert (a.policy_entry() is None) != (a.test_entry() is None)  # the suite's loop plays it, or its own driver
    if not a.learns:
        assert a.test_entry() is not None  # nothing trained: no policy file to load


def test_a_row_declares_one_way_to_test():
    with pytest.raises(ValueError, match="declare one of policy"):
        algorithms.Algorithm("x", "X", "m:C", "m:train")
    with pytest.raises(ValueError, match="declare one of policy"):
        algorithms.Algorithm("x", "X", "m:C", "m:train", policy="m:p", test="m:t")


def test_the_registries_are_derived():
    assert list(config.CONFIGS) == list(algorithms.TRAINED) == ["ma2c", "maa2c", "mappo", "maacktr",
                                                                "benchmarl-mappo"]
    assert algorithms.TRAINED_HERE == ("ma2c", "maa2c", "mappo", "maacktr")  # the others: repro.interop
    assert algorithms.EVAL_ONLY == {"mpc"}
    assert registry.BENCHMARKS == algorithms.BENCHMARKS == ("maa2c", "maacktr", "mappo")  # Table III's row order
    assert registry.VARIANT_BENCHMARKS == ("mappo", "maacktr")
    assert [n for n, a in algorithms.ALGORITHMS.items() if a.supervised] == ["ma2c"]
    assert [n for n, a in algorithms.ALGORITHMS.items() if a.deterministic] == ["mpc"]
    assert registry.BENCHMARK_LABELS["mpc"] == "MPC" and registry.PALETTE == {
        "ma2c": 3, "maa2c": 0, "mappo": 2, "maacktr": 5, "benchmarl-mappo": 4, "ours": 3}


def test_the_derived_names_follow_a_row_added_to_the_table(monkeypatch):
    stub = dataclasses.replace(algorithms.get("maa2c"), name="stub", label="Stub", benchmark=-1)
    monkeypatch.setitem(algorithms.ALGORITHMS, "stub", stub)
    assert algorithms.BENCHMARKS[0] == "stub" and "stub" in algorithms.TRAINED
    assert algorithms.get("stub") is stub


def test_an_unknown_algorithm_is_one_line():
    with pytest.raises(ValueError, match="unknown algo 'dqn'; choose one of ma2c, maa2c, mappo, maacktr, mpc, "
                                         "benchmarl-mappo"):
        algorithms.get("dqn")


def test_the_library_mappo_is_tested_without_the_library():
    """benchmarl-mappo (issue 30) trains only with the interop extra, but its config and policy import without
    it, so its cached runs are tested, tabulated and drawn by the default install."""
    import sys

    a = algorithms.get("benchmarl-mappo")
    assert a.config_class() is config.BenchMARLMAPPOConfig and callable(a.policy_entry())
    assert a.benchmark is None  # not one of Table III's benchmarks
    assert "benchmarl" not in sys.modules or "repro.interop.merge_task" in sys.modules


# --- a row added through the entry-point group, as an installed package adds one --------------------------------
STUB_MODULE = '''
from dataclasses import dataclass
from typing import ClassVar

from repro.algorithms import Algorithm
from repro.algos.config import BenchmarkConfig


@dataclass
class StubConfig(BenchmarkConfig):
    ALGO: ClassVar[str] = "stub"

    algo: str = "stub"
    """Algorithm: stub (a row added to the table by a test)."""
    width: int = 3
    """A field only this algorithm has."""


# a benchmark of the paper's tables after the paper's three: the registry and every command must take it
ROW = Algorithm("stub", "Stub", "stub_algo:StubConfig", "repro.algos.maa2c:train",
                policy="repro.algos.maa2c:load_policy", benchmark=3)
'''
COMMANDS = [["--help"], ["train", "--help"], ["eval", "--help"], ["figure", "list"], ["table", "--help"],
            ["sweep", "table3", "--dry-run", "--algo", "stub", "--data-dir", "data"],
            ["sweep", "leaderboard", "--dry-run", "--algo", "stub,mpc", "--data-dir", "data"]]
def _installed(site, entry_points: str) -> None:
    """A distribution in ``site`` as pip installs one: its module and a dist-info with entry_points.txt."""
    (site / "stub_algo.py").write_text(STUB_MODULE)
    info = site / "stub_algo-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: stub-algo\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(entry_points)


def _run_commands(site, tmp_path):
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    driver = ("import json, sys\nfrom repro.cli import main\n"
              "print(json.dumps([main(argv) for argv in json.loads(sys.argv[1])]))\n"
              "from repro import algorithms\nprint(json.dumps(list(algorithms.BENCHMARKS)))\n")
    env = {**os.environ, "PYTHONPATH": f"{root}{os.pathsep}{site}", "COLUMNS": "200"}  # figure list: the cache
    out = subprocess.run([sys.executable, "-c", driver, json.dumps(COMMANDS)], capture_output=True, text=True,
                         env=env, cwd=tmp_path, timeout=300)
    lines = out.stdout.strip().splitlines()
    return out.returncode, json.loads(lines[-2]), json.loads(lines[-1]), out.stdout, out.stderr


def test_a_row_added_to_the_table_breaks_no_command(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    (tmp_path / "data").mkdir()
    _installed(site, "[repro.algorithms]\nstub = stub_algo:ROW\n")
    code, codes, benchmarks, stdout, stderr = _run_commands(site, tmp_path)
    assert code == 0 and codes == [0] * len(COMMANDS), (codes, stderr)
    assert benchmarks == ["maa2c", "maacktr", "mappo", "stub"]
    assert "stub (Stub)" in " ".join(stdout.split()) and "--width" in stdout  # its row and its config in the help
    assert "error" not in stderr


def test_a_broken_plugin_is_one_line_and_the_commands_go_on(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    (tmp_path / "data").mkdir()
    _installed(site, "[repro.algorithms]\nbroken = no_such_module_here:ROW\nnot-a-row = stub_algo:StubConfig\n"
                     "stub = stub_algo:ROW\n")
    code, codes, benchmarks, _, stderr = _run_commands(site, tmp_path)
    assert code == 0 and codes == [0] * len(COMMANDS), (codes, stderr)
    assert benchmarks == ["maa2c", "maacktr", "mappo", "stub"]  # the good plugin still loads
    errors = [line for line in stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 2, stderr
    assert "'broken' (no_such_module_here:ROW) not loaded: ModuleNotFoundError" in errors[0]
    assert "'not-a-row'" in errors[1] and "not a repro.algorithms.Algorithm" in errors[1]
