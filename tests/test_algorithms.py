"""repro.algorithms: the one table of algorithms, and what the other layers derive from it."""

import pytest

from repro import algorithms
from repro.algos import config
from repro.experiments import registry


@pytest.mark.parametrize("name", list(algorithms.ALGORITHMS))
def test_each_entry_names_its_config_and_module(name):
    a = algorithms.ALGORITHMS[name]
    cls = config.config_class(name)
    assert cls.ALGO == name if hasattr(cls, "ALGO") else cls().algo == name
    mod = a.load_module()
    assert hasattr(mod, "test_run" if a.eval_only else "train")


def test_the_registries_are_derived():
    assert list(config.CONFIGS) == list(algorithms.TRAINED) == ["ma2c", "maa2c", "mappo", "maacktr",
                                                                "benchmarl-mappo"]
    assert algorithms.TRAINED_HERE == ("ma2c", "maa2c", "mappo", "maacktr")  # the others: repro.interop
    assert algorithms.EVAL_ONLY == {"mpc"}
    assert registry.BENCHMARKS == ("maa2c", "maacktr", "mappo")  # Table III's row order
    assert registry.VARIANT_BENCHMARKS == ("mappo", "maacktr")
    assert registry.BENCHMARK_LABELS["mpc"] == "MPC" and registry.PALETTE == {
        "ma2c": 3, "maa2c": 0, "mappo": 2, "maacktr": 5, "benchmarl-mappo": 4, "ours": 3}


def test_an_unknown_algorithm_is_one_line():
    with pytest.raises(ValueError, match="unknown algo 'dqn'; choose one of ma2c, maa2c, mappo, maacktr, mpc, "
                                         "benchmarl-mappo"):
        algorithms.get("dqn")


def test_the_library_mappo_is_tested_without_the_library():
    """benchmarl-mappo (issue 30) trains only with the interop extra, but its module (config, policy) imports
    without it, so its cached runs are tested, tabulated and drawn by the default install."""
    import sys

    mod = algorithms.get("benchmarl-mappo").load_module()
    assert mod.TrainConfig is config.BenchMARLMAPPOConfig and callable(mod.load_policy)
    assert not algorithms.get("benchmarl-mappo").benchmark  # not one of Table III's benchmarks
    assert "benchmarl" not in sys.modules or "repro.interop.merge_task" in sys.modules
