"""The configs: MA2C's defaults and coercion, and one-line ValueErrors for bad input (every algorithm's config
of the ALGORITHMS table; each algorithm's own fields are its test file's)."""

import dataclasses

import pytest
from algo_test_helpers import CASE_IDS, CASES, case_config

from repro import algorithms
from repro.algorithms import TRAINED
from repro.algos.config import CONFIGS, EVAL_CAV_OFFSET_BY_LANES, TrainConfig
from repro.config import field_docs
from repro.scenario import LANE_COUNTS as LANES
from repro.scenario import MAX_CAV_BY_LANES, MODES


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


def test_every_learning_config_extends_the_a2c_config():
    """Our learning algorithms build on the A2C update; another library's (repro.interop) has its own, but is
    a benchmark's run all the same (global reward, no supervisor)."""
    from repro.algorithms import ALGORITHMS
    from repro.algos.config import A2CConfig, BenchmarkConfig

    for name in TRAINED:
        ours = not ALGORITHMS[name].library
        assert issubclass(CONFIGS[name], A2CConfig) == ours
        assert issubclass(CONFIGS[name], BenchmarkConfig) == (name != "ma2c")
        assert CONFIGS[name]().reward == ("local" if name == "ma2c" else "global")  # the benchmarks' default


def test_numbers_are_coerced_so_the_hash_is_stable():
    cfg = TrainConfig(w_c=200, seed="3", tn=8.0, episodes=10.0)
    assert isinstance(cfg.w_c, float) and cfg.seed == 3 and cfg.tn == 8 and cfg.episodes == 10


def test_every_evaluation_cav_count_exists_in_its_mode():
    for lanes in LANES:
        for mode in MODES:
            assert EVAL_CAV_OFFSET_BY_LANES[lanes][mode] + 2 <= MAX_CAV_BY_LANES[lanes][mode]


# bad input every config refuses (where it has the fields), with the words of its one-line error
BAD = [({"algo": "dqn"}, "unknown algo"), ({"mode": "extreme"}, "unknown mode"), ({"reward": "team"}, "unknown reward"),
       ({"backend": "sumo"}, "unknown backend"), ({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"),
       ({"episodes": 0}, "episodes"), ({"eval_every": 0}, "eval_every"), ({"eval_episodes": 4}, "eval_episodes"),
       ({"w_c": "lots"}, "w_c"), ({"init_from": ""}, "init_from"), ({"lr": 0}, "lr"), ({"gamma": 1.5}, "gamma"),
       ({"reward_scale": 0}, "reward_scale"), ({"grad_clip": 0}, "grad_clip"), ({"entropy_coef": -1}, "entropy_coef"),
       ({"value_coef": -1}, "value_coef"), ({"rms_alpha": 1.0}, "rms_alpha"), ({"rms_eps": 0}, "rms_eps")]
BAD_TN = {True: [({"tn": 0}, "tn"), ({"tn": -3}, "tn")], False: [({"tn": 8}, "tn must be None")]}


def _bad_inputs():
    for case, case_id in zip(CASES, CASE_IDS, strict=True):
        cls = CONFIGS[case[0]]
        names = {f.name for f in dataclasses.fields(cls)}
        other = ({"algo": next(a for a in TRAINED if a != case[0])}, "unknown algo")  # another algorithm's name
        for kwargs, words in BAD + BAD_TN[algorithms.get(cls.ALGO).supervised] + [other]:
            if set(kwargs) <= names:
                yield pytest.param(case, kwargs, words, id=f"{case_id}-{'-'.join(map(str, kwargs.items()))}")


@pytest.mark.parametrize(("case", "kwargs", "words"), _bad_inputs())
def test_bad_input_is_a_one_line_value_error(case, kwargs, words):
    with pytest.raises(ValueError) as e:
        case_config(case, **kwargs)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_multi_lane_fields():
    from repro import runs
    from repro.algos.evaluate import eval_schedule

    assert eval_schedule("hard", 3, lanes=2) == [(0, 6), (20, 7), (40, 8)]
    assert eval_schedule("easy", 3) == [(0, 1), (20, 2), (40, 3)]
    # added later: hashed only when not the default, so the ids of single-lane runs stay as they were
    assert runs.config_hash(TrainConfig(lanes=1, w_l=None)) == runs.config_hash(TrainConfig())
    assert "lanes" not in runs.semantic_config(TrainConfig()) and "w_l" not in runs.semantic_config(TrainConfig())
    two = TrainConfig(lanes=2)
    assert runs.semantic_config(two)["lanes"] == 2 and runs.config_hash(two) != runs.config_hash(TrainConfig())
    assert runs.run_name(TrainConfig(lanes=2, tn=8, w_l=1)) == "ma2c-hard-local-wc200-tn8-lanes2-wl1-store-proposed-s0"
    assert TrainConfig(lanes="2", w_l=2).w_l == 2.0 and TrainConfig(eval_episodes=3, lanes=2).lanes == 2


@pytest.mark.parametrize("kwargs, words", [
    ({"lanes": 3}, "lanes must be 1 or 2"),
    ({"lanes": 0}, "lanes must be 1 or 2"),
    ({"lanes": "two"}, "lanes must be an integer"),
    ({"w_l": -1}, "w_l must be >= 0"),
    ({"w_l": "x"}, "w_l must be a number"),
])
def test_bad_multi_lane_input(kwargs, words):
    with pytest.raises(ValueError) as e:
        TrainConfig(**kwargs)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_the_library_mappo_config_keeps_the_library_defaults_and_checks_its_fields():
    """benchmarl-mappo (repro.interop): BenchMARL 1.5.2's defaults (compared with the library's own yaml files in
    tests/interop), the budget in frames, one-line errors."""
    from repro.algos.config import BenchMARLMAPPOConfig

    cfg = BenchMARLMAPPOConfig(mode="hard")
    assert (cfg.lr, cfg.adam_eps, cfg.clip_grad_val, cfg.lmbda, cfg.entropy_coef, cfg.hidden) == \
        (5e-5, 1e-6, 5.0, 0.9, 0.0, 256)
    assert (cfg.frames_per_batch, cfg.n_envs, cfg.minibatch_iters, cfg.minibatch_size) == (6000, 10, 45, 400)
    assert cfg.reward == "global" and cfg.tn is None and cfg.max_frames() == 2_000_000
    assert BenchMARLMAPPOConfig(episodes=30).max_frames() == 3000
    for bad, message in [({"tn": 8}, "tn must be None"), ({"frames_per_batch": 1005}, "multiple of n_envs"),
                         ({"lmbda": 1.5}, "lmbda"), ({"clip_epsilon": 0.0}, "clip_epsilon"), ({"lanes": 3}, "lanes"),
                         ({"hidden": 0}, "hidden must be >= 1")]:
        with pytest.raises(ValueError, match=message):
            BenchMARLMAPPOConfig(**bad)
