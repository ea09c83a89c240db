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
