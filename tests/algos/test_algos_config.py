"""TrainConfig: defaults, coercion, and one-line ValueErrors for bad input."""

import dataclasses

import pytest

from repro.algos.config import EVAL_CAV_OFFSET, MAX_CAV, MODES, TrainConfig
from repro.config import field_docs


def test_defaults_are_the_papers():
    cfg = TrainConfig()
    assert (cfg.algo, cfg.mode, cfg.seed, cfg.reward) == ("ma2c", "hard", 0, "local")
    assert (cfg.w_c, cfg.tn, cfg.init_from) == (200.0, None, None)
    assert (cfg.episodes, cfg.eval_every, cfg.eval_episodes, cfg.backend) == (20000, 200, 3, "fast")
    assert (cfg.lr, cfg.rms_alpha, cfg.rms_eps, cfg.grad_clip) == (5e-4, 0.99, 1e-5, 5.0)
    assert (cfg.gamma, cfg.reward_scale, cfg.entropy_coef, cfg.value_coef) == (0.99, 20.0, 0.01, 1.0)


def test_every_field_has_a_one_line_docstring():
    docs = field_docs(TrainConfig)
    for f in dataclasses.fields(TrainConfig):
        assert docs.get(f.name), f"field {f.name} has no docstring"
        assert "\n" not in docs[f.name]


def test_numbers_are_coerced_so_the_hash_is_stable():
    cfg = TrainConfig(w_c=200, seed="3", tn=8.0, episodes=10.0)
    assert isinstance(cfg.w_c, float) and cfg.seed == 3 and cfg.tn == 8 and cfg.episodes == 10


def test_constants_match_the_simulator():
    from repro.sim import scene

    assert MODES == scene.MODES
    assert MAX_CAV == scene.MAX_CAV
    for mode in MODES:  # every evaluation CAV count exists in the mode
        assert EVAL_CAV_OFFSET[mode] + 2 <= scene.MAX_CAV[mode]
        assert EVAL_CAV_OFFSET[mode] >= scene.DENSITY[mode][0][0]


@pytest.mark.parametrize("kwargs, words", [
    ({"algo": "dqn"}, "unknown algo"),
    ({"mode": "extreme"}, "unknown mode"),
    ({"reward": "team"}, "unknown reward"),
    ({"backend": "sumo"}, "unknown backend"),
    ({"tn": 0}, "tn"),
    ({"tn": -3}, "tn"),
    ({"seed": -1}, "seed"),
    ({"episodes": 0}, "episodes"),
    ({"eval_every": 0}, "eval_every"),
    ({"eval_episodes": 4}, "eval_episodes"),
    ({"lr": 0}, "lr"),
    ({"gamma": 1.5}, "gamma"),
    ({"w_c": "lots"}, "w_c"),
    ({"seed": 1.5}, "seed"),
    ({"init_from": ""}, "init_from"),
])
def test_bad_input_is_a_one_line_value_error(kwargs, words):
    with pytest.raises(ValueError) as e:
        TrainConfig(**kwargs)
    assert words in str(e.value) and "\n" not in str(e.value)
