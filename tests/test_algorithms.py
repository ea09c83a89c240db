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
    assert list(config.CONFIGS) == list(algorithms.TRAINED) == ["ma2c", "maa2c", "mappo", "maacktr"]
    assert algorithms.EVAL_ONLY == {"mpc"}
    assert registry.BENCHMARKS == ("maa2c", "maacktr", "mappo")  # Table III's row order
    assert registry.VARIANT_BENCHMARKS == ("mappo", "maacktr")
    assert registry.BENCHMARK_LABELS["mpc"] == "MPC" and registry.PALETTE == {
        "ma2c": 3, "maa2c": 0, "mappo": 2, "maacktr": 5, "ours": 3}


def test_an_unknown_algorithm_is_one_line():
    with pytest.raises(ValueError, match="unknown algo 'dqn'; choose one of ma2c, maa2c, mappo, maacktr, mpc"):
        algorithms.get("dqn")
