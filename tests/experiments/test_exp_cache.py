"""The run cache's reader: the run directories no artifact declares (``repro cache orphans``), on tmp caches."""

import csv
import os

from repro import runs
from repro.experiments import cache, registry

from helpers.fake_trainer import fake_cache


def _declared():
    return [s.run_id for s in registry.declared_runs()]


def test_declared_runs_are_every_artifacts_grid_with_its_parents():
    ids = set(_declared())
    for art in registry.ARTIFACTS.values():
        for spec in art.specs():
            assert {s.run_id for s in spec.lineage()} <= ids
    assert len(ids) == len(_declared())  # each once


def test_orphans_are_the_undeclared_run_directories_largest_first(tmp_path):
    fake_cache(tmp_path, ["fig1"], budget="full")  # declared: kept off the list
    fake_cache(tmp_path, ["fig1"], budget="smoke")  # the same runs at another budget: other run ids
    stray = tmp_path / "runs" / "not-a-run"
    stray.mkdir()
    (stray / "notes.txt").write_bytes(b"x" * 12345)
    (tmp_path / "runs" / "a-file").write_text("not a directory")
    smoke = {s.run_id for s in registry.topological(s.with_budget("smoke") for s in registry.get("fig1").specs())}
    found = cache.orphans(tmp_path, _declared())
    assert {o.path.name for o in found} == smoke | {"not-a-run"}
    assert [o.size for o in found] == sorted((o.size for o in found), reverse=True)
    by_name = {o.path.name: o for o in found}
    assert by_name["not-a-run"].size == 12345 and by_name["not-a-run"].training_pid is None
    run = next(iter(smoke))
    assert by_name[run].size == sum(p.stat().st_size for p in (tmp_path / "runs" / run).iterdir())
    assert cache.orphans(tmp_path, _declared() + sorted(smoke) + ["not-a-run"]) == []


def test_deleting_keeps_the_declared_runs_and_a_run_in_training(tmp_path):
    fake_cache(tmp_path, ["fig1"], budget="full")
    fake_cache(tmp_path, ["fig1"], budget="smoke")
    cache.write_index(tmp_path)
    found = cache.orphans(tmp_path, _declared())
    busy = found[0].path
    (busy / runs.LOCK).write_text(f"{os.getpid()}\n")  # a live process (this one) trains in it
    found = cache.orphans(tmp_path, _declared())
    assert [o.training_pid for o in found if o.path == busy] == [os.getpid()]
    deleted = cache.delete_orphans(tmp_path, found)
    assert {o.path for o in deleted} == {o.path for o in found} - {busy}
    left = {d.name for d in (tmp_path / "runs").iterdir()}
    assert left == set(_declared()) & left | {busy.name} and busy.is_dir()
    assert {s.run_id for s in registry.topological(registry.get("fig1").specs())} <= left
    with open(tmp_path / cache.INDEX) as f:
        assert {row["run_id"] for row in csv.DictReader(f)} == left  # INDEX.csv rewritten
