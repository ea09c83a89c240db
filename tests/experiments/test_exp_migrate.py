"""The migration of cached runs to timing.json: the files it leaves are the ones the current code writes."""

import json

import pandas as pd

from repro import runs
from repro.experiments.migrate import migrate, move_wall_clock_columns

TEST_ROWS = [{"seed": 20 * i, "n_cav": 2 + i % 2, "return": 10.0 / (i + 3), "avg_speed": 25.0 + i / 7,
              "crashed": i == 1, "steps": 100 - i, "merged": i != 1, "interventions": i,
              "supervisor_ms": 0.1 * (i + 1)} for i in range(4)]
TRAIN_ROWS = [{"episode": i, "n_cav": 2, "steps": 100, "return": 1.0 / (i + 7), "avg_speed": 20.0 + i / 3,
               "crashed": False, "merged": True, "interventions": 1, "supervisor_ms": 0.05 * i,
               "loss": -0.1 * i, "entropy": 1.6 - i / 9} for i in range(5)]
LEGACY_TEST = ("seed", "n_cav", "return", "avg_speed", "crashed", "steps", "merged", "interventions",
               "supervisor_ms")
LEGACY_TRAIN = ("episode", "n_cav", "steps", "return", "avg_speed", "crashed", "merged", "interventions",
                "supervisor_ms", "loss", "entropy")


def _columns(rows, order):
    return {c: [r[c] for r in rows] for c in order}


def _legacy_run(d):
    """A run directory as the code before timing.json wrote it."""
    runs.atomic_write_json(d / runs.MANIFEST, {"run_id": d.name, "status": "complete", "config": {}})
    runs.atomic_write_csv(d / runs.TEST_CSV, _columns(TEST_ROWS, LEGACY_TEST), LEGACY_TEST)
    runs.atomic_write_csv(d / runs.TRAIN_CSV, _columns(TRAIN_ROWS, LEGACY_TRAIN), LEGACY_TRAIN,
                          runs.TRAIN_FLOAT_FORMAT)
    runs.atomic_write_json(d / runs.TEST_JSON, {"run_id": d.name, "episodes": 4, "merge_rate": 0.75,
                                                 "interventions_mean": 1.5, "supervisor_ms_mean": 0.25})
    return d


def test_migrated_files_equal_what_the_current_writers_produce(tmp_path):
    d = _legacy_run(tmp_path / "runs" / "r1")
    assert migrate(tmp_path) == ["r1"]
    want = tmp_path / "want"
    runs.atomic_write_csv(want / "test.csv", _columns(TEST_ROWS, runs.TEST_COLUMNS), runs.TEST_COLUMNS)
    runs.atomic_write_csv(want / "train.csv.gz", _columns(TRAIN_ROWS, runs.TRAIN_COLUMNS), runs.TRAIN_COLUMNS,
                          runs.TRAIN_FLOAT_FORMAT)
    assert (d / "test.csv").read_bytes() == (want / "test.csv").read_bytes()
    assert (d / "train.csv.gz").read_bytes() == (want / "train.csv.gz").read_bytes()
    assert list(json.loads((d / "test.json").read_text())) == ["run_id", "episodes", "merge_rate",
                                                                "interventions_mean"]
    timing = runs.read_timing(d)
    assert timing["test"]["supervisor_ms_mean"] == pd.Series([r["supervisor_ms"] for r in TEST_ROWS]).mean()
    assert timing["train"]["supervisor_ms_mean"] == sum(0.05 * i for i in range(5)) / 5


def test_migration_is_idempotent_and_skips_runs_in_training(tmp_path):
    d = _legacy_run(tmp_path / "runs" / "r1")
    migrate(tmp_path)
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    assert migrate(tmp_path) == [] and not move_wall_clock_columns(d)
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before
    running = _legacy_run(tmp_path / "runs" / "r2")
    runs.atomic_write_json(running / runs.MANIFEST, {"run_id": "r2", "status": "running"})
    assert migrate(tmp_path) == [] and "supervisor_ms" in (running / "test.csv").read_text()
