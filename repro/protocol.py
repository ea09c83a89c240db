"""The evaluation protocol (DECISIONS.md §2), torch-free: which episodes a run is evaluated and tested on, the
streams of its policy's generators, and the test's summary.  ``repro.algos.evaluate`` plays the episodes (the
torch episode loop); the CLI, the experiments and the figures read the protocol here without torch.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from repro import algorithms, runs
from repro.runs import POWER_EPISODES, POWER_EPISODES_EVAL_ONLY
from repro.scenario import DENSITY_BY_LANES, MODES
from repro.stats import mean_ci

EVAL_SEEDS = (0, 20, 40)  # the in-training evaluation's episodes
TEST_SEEDS = tuple(range(0, 600, 20))  # the paper's final test: 0, 20, ..., 580
# The high-power test set: 500 episodes with seeds disjoint from the paper's 30; an evaluation-only method (the
# MPC, about 9 s per Hard episode) plays its first 200.
POWER_SEEDS = tuple(1_000_000 + 20 * k for k in range(POWER_EPISODES))
# Streams of the policy's torch generators, derived from the run seed (repro.algos.evaluate.policy_generator);
# 4 is MAACKTR's Fisher noise and the rollout's (repro.algos.maacktr, repro.experiments.replay).
STREAM_INIT, STREAM_TRAIN, STREAM_EVAL, STREAM_TEST = 0, 1, 2, 3
STREAM_POWER = 5
# Evaluation episode i runs i + offset CAVs, the offset being the density's lowest CAV count.
EVAL_CAV_OFFSET_BY_LANES = {lanes: {m: d[m][0][0] for m in MODES} for lanes, d in DENSITY_BY_LANES.items()}


def power_seeds(algo: str) -> tuple[int, ...]:
    """The power-set episodes an algorithm plays: all 500, the first 200 for an evaluation-only one."""
    return POWER_SEEDS if algorithms.get(algo).learns else POWER_SEEDS[:POWER_EPISODES_EVAL_ONLY]


def eval_schedule(mode: str, episodes: int = 3, lanes: int = 1) -> list[tuple[int, int]]:
    """(seed, n_cav) of the in-training evaluation episodes: seeds 0, 20, 40 with i + the density's lowest
    CAV count (1/2/4 for Easy/Medium/Hard; 2/4/6 with two through lanes)."""
    return [(EVAL_SEEDS[i], i + EVAL_CAV_OFFSET_BY_LANES[lanes][mode]) for i in range(episodes)]


def summarize_test(rows: list[dict]) -> dict:
    """test.json: collision rate, speed and return with 95 % bootstrap CIs, merge rate, interventions (no
    wall-clock time: those go to timing.json)."""
    col = {k: np.array([r[k] for r in rows], dtype=np.float64) for k in runs.TEST_COLUMNS}
    return {
        "episodes": len(rows),
        "collision_rate": mean_ci(col["crashed"]),
        "avg_speed": mean_ci(col["avg_speed"]),
        "return": mean_ci(col["return"]),
        "merge_rate": float(col["merged"].mean()),
        "interventions_mean": float(col["interventions"].mean()),
    }


def write_test(run_dir: Path, manifest: dict, rows: list[dict]) -> dict:
    """Write a run's final-test episodes (test.csv) and their summary (test.json); return the summary."""
    runs.atomic_write_csv(run_dir / runs.TEST_CSV, {k: [r[k] for r in rows] for k in runs.TEST_COLUMNS},
                          runs.TEST_COLUMNS)
    summary = {"run_id": manifest["run_id"], **summarize_test(rows)}
    runs.update_timing(run_dir, test=runs.wall_clock_means(rows))  # before test.json: it marks completion
    runs.atomic_write_json(run_dir / runs.TEST_JSON, summary)
    return summary
