"""The leaderboard: the declared methods and any other algorithm of the cache, with numbers re-derived from the
run files (fake caches)."""

import json
import shutil

import numpy as np
import pytest

from repro import runs, stats
from repro.experiments import registry
from repro.experiments.leaderboard import COLUMNS, leaderboard_frame
from repro.experiments.results import find_runs

from helpers.fake_trainer import fake_cache


@pytest.fixture
def cache(tmp_path):
    fake_cache(tmp_path, ["leaderboard"], budget="smoke")
    return tmp_path


def _tests(recs):
    return [runs.read_run_csv(r.path, runs.TEST_CSV) for r in recs]


def test_the_rows_are_the_declared_methods_reference_first_with_re_derived_numbers(cache):
    art = registry.get("leaderboard", "table")
    df = leaderboard_frame(cache, "hard", budget="smoke", n_boot=200)
    assert list(df.columns) == COLUMNS
    assert df.method.iloc[0] == art.reference
    hard = [g for g in art.groups if g.mode == "hard"]
    assert set(df.method) == {g.label for g in hard}
    found = find_runs(art, "smoke", cache, allow_partial=True)
    ref = found.records[("hard", art.reference)]
    ref_scores = np.array([t["return"].mean() for t in _tests(ref)])
    for g in hard:
        row = df[df.method == g.label].iloc[0]
        tests = _tests(found.records[("hard", g.label)])
        assert row.n_seeds == len(tests) and row.algo == g.specs[0].config.algo
        crashed = np.concatenate([t["crashed"].to_numpy(dtype=float) for t in tests])
        assert row.collision_rate == pytest.approx(crashed.mean())
        assert row.collision_ci_low <= row.collision_rate <= row.collision_ci_high
        scores = np.array([t["return"].mean() for t in tests])
        assert row.iqm_return == pytest.approx(stats.iqm([scores]))
        if g.label == art.reference:
            assert np.isnan(row.p_improvement)
        else:
            assert row.p_improvement == pytest.approx(stats.probability_of_improvement([scores], [ref_scores]))


def test_a_run_of_an_undeclared_algorithm_gets_its_own_row_once_tested(cache):
    art = registry.get("leaderboard", "table")
    src = find_runs(art, "smoke", cache, allow_partial=True).records[("hard", "MAPPO")][0].path
    for seed in (0, 1):  # two seeds of one configuration of an algorithm nothing declares: one row
        dst = cache / "runs" / f"my-plugin-hard-s{seed}"
        shutil.copytree(src, dst)
        manifest = json.loads((dst / runs.MANIFEST).read_text())
        manifest["config"] = {**manifest["config"], "algo": "my-plugin", "seed": seed}
        manifest["run_id"] = dst.name
        (dst / runs.MANIFEST).write_text(json.dumps(manifest))
    df = leaderboard_frame(cache, "hard", budget="smoke", n_boot=200)
    row = df[df.method == "my-plugin"]
    assert len(row) == 1 and row.iloc[0].n_seeds == 2 and row.iloc[0].algo == "my-plugin"
    assert not np.isnan(row.iloc[0].p_improvement)
    (cache / "runs" / "my-plugin-hard-s1" / runs.TEST_CSV).unlink()  # not tested: not complete, not counted
    (cache / "runs" / "my-plugin-hard-s1" / runs.TEST_JSON).unlink(missing_ok=True)
    df = leaderboard_frame(cache, "hard", budget="smoke", n_boot=200)
    assert df[df.method == "my-plugin"].iloc[0].n_seeds == 1


def test_a_mode_without_runs_lists_the_declared_methods_untested(tmp_path):
    (tmp_path / "runs").mkdir()
    df = leaderboard_frame(tmp_path, "hard", budget="smoke", n_boot=50)
    assert (df.n_seeds == 0).all() and df.collision_rate.isna().all()


def test_an_algorithm_without_its_declared_runs_shows_the_runs_it_has(cache):
    """A declared algorithm whose declared runs are not cached (e.g. a plugin trained with --episodes 20) is listed
    by the runs it has, one row per configuration, in place of its empty declared row."""
    art = registry.get("leaderboard", "table")
    recs = find_runs(art, "smoke", cache, allow_partial=True).records[("hard", "MAPPO")]
    keep = recs[0].path
    other = cache / "runs" / "mappo-hard-other-budget"
    shutil.copytree(keep, other)
    manifest = json.loads((other / runs.MANIFEST).read_text())
    manifest["config"] = {**manifest["config"], "episodes": 20}
    manifest["run_id"] = other.name
    (other / runs.MANIFEST).write_text(json.dumps(manifest))
    for r in recs:
        shutil.rmtree(r.path)
    df = leaderboard_frame(cache, "hard", budget="smoke", n_boot=100)
    mappo = df[df.algo == "mappo"]
    assert len(mappo) == 1 and mappo.iloc[0].n_seeds == 1 and not np.isnan(mappo.iloc[0].collision_rate)
