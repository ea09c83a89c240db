"""The evaluation protocol's fixed facts (DECISIONS.md §2), torch-free: which episodes a run is evaluated and
tested on, and the streams of its policy's generators.  ``repro.algos.evaluate`` plays them."""

from __future__ import annotations

from repro import algorithms
from repro.runs import POWER_EPISODES, POWER_EPISODES_EVAL_ONLY

EVAL_SEEDS = (0, 20, 40)  # the in-training evaluation's episodes
TEST_SEEDS = tuple(range(0, 600, 20))  # the paper's final test: 0, 20, ..., 580
# The high-power test set: 500 episodes with seeds disjoint from the paper's 30; an evaluation-only method (the
# MPC, about 9 s per Hard episode) plays its first 200.
POWER_SEEDS = tuple(1_000_000 + 20 * k for k in range(POWER_EPISODES))
# Streams of the policy's torch generators, derived from the run seed (repro.algos.evaluate.policy_generator);
# 4 is MAACKTR's Fisher noise and the rollout's (repro.algos.maacktr, repro.experiments.replay).
STREAM_INIT, STREAM_TRAIN, STREAM_EVAL, STREAM_TEST = 0, 1, 2, 3
STREAM_POWER = 5


def power_seeds(algo: str) -> tuple[int, ...]:
    """The power-set episodes an algorithm plays: all 500, the first 200 for an evaluation-only one."""
    return POWER_SEEDS[:POWER_EPISODES_EVAL_ONLY] if algorithms.get(algo).eval_only else POWER_SEEDS
