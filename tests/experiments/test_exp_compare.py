"""Scorecard and tolerance checks on fake caches."""

from pathlib import Path

import pytest

from repro.experiments import claims, compare, tolerances
from repro.experiments.paper_numbers import TABLE_CELLS

from helpers.fake_trainer import fake_cache


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    d = tmp_path_factory.mktemp("cache")
    fake_cache(d, ["fig8", "table1", "fig9", "fig11"], budget="smoke",
               missing=("ma2c-medium-local-wc1000-s0",))
    return d


def test_paper_numbers_cover_the_three_tables():
    assert sum(k[0] == "table1" for k in TABLE_CELLS) == 10
    assert sum(k[0] == "table2" for k in TABLE_CELLS) == 3 * (9 + 9 + 8)
    assert sum(k[0] == "table3" for k in TABLE_CELLS) == 3 * 5 * 2
    assert TABLE_CELLS[("table2", "hard", "bs + T_n=8", "decision_time_ms")] == 28.13
    assert TABLE_CELLS[("table1", "medium", "w_c=10", "collision_rate")] == 0.1


def test_scorecard_without_runs_says_not_run_yet(tmp_path):
    (tmp_path / "runs").mkdir()  # an empty run cache (no cache at all is an error: test_cli)
    out = compare.compare(tmp_path, out=tmp_path / "reproduction.md")
    text = out.read_text()
    # Table II's supervised cells again, as coded (the legacy supervisor, tableS2)
    coded = sum(k[0] == "table2" and k[2] != "bs" for k in TABLE_CELLS)
    assert coded == 3 * 8 * 3
    assert text.count("| not run yet |") >= len(TABLE_CELLS) + coded
    assert f"{len(TABLE_CELLS)} not run yet" in text and f"0 not judged, {coded} not run yet" in text
    untestable = sum(c.test == "not_testable" for c in claims.CLAIMS)
    assert (f"claims: 0 hold, 0 fail, 0 inconclusive, {untestable} not testable, "
            f"{len(claims.CLAIMS) - untestable} not run yet") in text


def test_scorecard_with_runs(cache, tmp_path):
    text = compare.compare(cache, out=tmp_path / "r.md", budget="smoke").read_text()
    assert "w_c=1000 | 0 | " in text and "(2/3 seeds)" in text  # one seed missing
    assert "| **outside** |" in text or "| consistent |" in text
    # the fake data follow the paper on the reward design's curves (A1: local above global in every density)
    assert next(ln for ln in text.splitlines() if ln.startswith("| A1 |")).endswith("| holds |")
    assert compare.scorecard(cache, "smoke") == compare.scorecard(cache, "smoke")  # deterministic


def test_regenerating_keeps_the_hand_written_discussion(tmp_path):
    (tmp_path / "runs").mkdir()
    out = tmp_path / "reproduction.md"
    compare.compare(tmp_path, out=out)
    generated = out.read_text()
    out.write_text("stale scorecard\n" + compare.DISCUSSION_MARKER + "\n## Discussion\n\nOurs differ because.\n")
    text = compare.compare(tmp_path, out=out).read_text()
    assert text.startswith(generated) and "stale" not in text
    assert text.endswith(compare.DISCUSSION_MARKER + "\n## Discussion\n\nOurs differ because.\n")
    assert compare.compare(tmp_path, out=out).read_text() == text  # idempotent


def test_committed_scorecard_matches_the_cache():
    root = Path(__file__).resolve().parents[2]
    committed = (root / "docs" / "reproduction.md").read_text().split(compare.DISCUSSION_MARKER)[0]
    committed = committed.split(compare.SUMMARY_END)[-1].lstrip("\n")  # the hand-written summary is not generated
    assert committed.rstrip("\n") == compare.scorecard(root / "data").rstrip("\n"), \
        "docs/reproduction.md is stale: run `repro compare`"


def test_scorecard_ignores_unfinished_runs(tmp_path):
    # what is committed must not depend on runs a sweep is still training (a clean clone has none)
    finished, running = tmp_path / "finished", tmp_path / "running"
    fake_cache(finished, ["fig9"], budget="smoke", missing=("ma2c-hard-local-wc200-s0-cur",))
    fake_cache(running, ["fig9"], budget="smoke", partial=("ma2c-hard-local-wc200-s0-cur",))
    assert compare.scorecard(running, "smoke") == compare.scorecard(finished, "smoke")
    assert "| B2.1 | hard | – | [–, –] | > 0 | 2/3 | -/- | not run yet |" in compare.scorecard(running, "smoke")


def test_cell_verdicts_widen_our_interval_by_sqrt2_plus_the_paper_rounding():
    class Row:
        mean, ci_low, ci_high, n_seeds, upper_bound_0_events = 0.1, 0.05, 0.15, 3, float("nan")

    # [0.1 - 1.414 x 0.05 - 0.005, 0.1 + 1.414 x 0.05 + 0.005] = [0.0243, 0.1757]
    assert compare.cell_verdict("collision_rate", 0.0242, Row)[3] == "**outside**"
    assert compare.cell_verdict("collision_rate", 0.0250, Row)[3] == "consistent"
    assert compare.cell_verdict("collision_rate", 0.175, Row)[3] == "consistent"
    assert compare.cell_verdict("collision_rate", 0.18, Row)[3] == "**outside**"
    assert compare.cell_verdict("collision_rate", 0.03, Row)[1] == "[0.024, 0.176]"

    class NoCollision(Row):
        mean, ci_low, ci_high, upper_bound_0_events = 0.0, 0.0, 0.0, 0.0327  # 0 of 90 episodes

    assert compare.cell_verdict("collision_rate", 0.05, NoCollision)[3] == "consistent"  # <= 1.414 u + 0.005
    assert compare.cell_verdict("collision_rate", 0.06, NoCollision)[3] == "**outside**"
    assert compare.rounding_of(("table1", "medium", "w_c=10", "collision_rate")) == 0.05  # printed "0.1"
    assert compare.rounding_of(("table2", "hard", "bs", "collision_rate")) == 0.005
    assert compare.cell_verdict("decision_time_ms", 5.0, Row)[3] == "not judged (machine)"
    assert compare.cell_verdict("avg_speed", 20.0, None)[3] == "not run yet"


def write(tmp_path, text):
    p = tmp_path / "tolerances.toml"
    p.write_text(text)
    return p


def test_tolerances(cache, tmp_path):
    p = write(tmp_path, """
[[bound]]
artifact = "table1"
mode = "medium"
method = "w_c=200"
metric = "avg_speed"
min = 0.0
max = 100.0

[[bound]]
artifact = "table1"
mode = "medium"
method = "w_c=10"
metric = "collision_rate"
max = -1.0

[[bound]]
artifact = "fig9"
mode = "hard"
series = "bs + curriculum"
min = 1000.0

[[bound]]
artifact = "table3"
mode = "hard"
method = "MAPPO"
metric = "collision_rate"
max = 0.05
""")
    assert len(tolerances.load(p)) == 4
    v = tolerances.check(cache, p, budget="smoke")
    assert [x.bound.artifact for x in v] == ["table1", "fig9", "table3"]
    assert "> max -1" in str(v[0]) and "< min 1000" in str(v[1]) and "not in the cache" in str(v[2])
    assert len(tolerances.check(cache, p, budget="smoke", missing_ok=True)) == 2


@pytest.mark.parametrize("body, msg", [
    ('artifact = "table1"\nmode = "medium"\nmethod = "w_c=200"\nmetric = "avg_speed"\nmax = 1\nfoo = 1',
     "unknown key"),
    ('artifact = "table1"\nmode = "medium"\nmethod = "w_c=200"\nmetric = "avg_speed"', "give min, max"),
    ('artifact = "table1"\nmode = "medium"\nmethod = "w_c=7"\nmetric = "avg_speed"\nmax = 1', "has no"),
    ('artifact = "fig9"\nmode = "hard"\nmax = 1', "needs series"),
])
def test_tolerances_reject_bad_entries(tmp_path, body, msg):
    with pytest.raises(ValueError, match=msg):
        tolerances.load(write(tmp_path, "[[bound]]\n" + body + "\n"))


def test_suggested_bands_hold_on_their_cache_and_round_trip(cache, tmp_path):
    bounds = tolerances.suggest("table1", cache, budget="smoke")
    # 4 complete w_c columns x (collision, speed); w_c=1000 has a seed missing and gets no band
    assert len(bounds) == 8 and all(b.method != "w_c=1000" for b in bounds)
    assert all(0.0 <= b.min <= b.max <= 1.0 for b in bounds if b.metric == "collision_rate")
    assert all(b.max - b.min <= 1.5 + 1e-9 for b in bounds if b.metric == "avg_speed")
    p = write(tmp_path, tolerances.to_toml(bounds))
    assert tolerances.load(p) == bounds
    assert tolerances.check(cache, path=p, budget="smoke") == []


def test_rewriting_one_tables_bands_keeps_the_rest(cache, tmp_path):
    p = write(tmp_path, """# leading comment

[[bound]]
artifact = "fig9"
mode = "hard"
series = "bs + curriculum"
min = -1000.0

[[bound]]
artifact = "table1"
mode = "medium"
method = "w_c=10"
metric = "collision_rate"
max = 2.0
""")
    new = tolerances.rewrite("table1", cache, path=p, budget="smoke")
    bounds = tolerances.load(p)
    assert p.read_text().startswith("# leading comment\n")
    assert bounds[0].artifact == "fig9" and bounds[1:] == new == tolerances.suggest("table1", cache, "smoke")
    assert tolerances.rewrite("table1", cache, path=p, budget="smoke") == new and tolerances.load(p) == bounds


def test_the_scorecard_joins_paper_cells_on_what_the_runs_are():
    """Every paper cell names a row label; its join key is the declared method's structured columns, distinct within
    a table (so a relabelled row still finds its numbers, and two labels of one method could not)."""
    from repro.experiments import compare, registry
    from repro.experiments.paper_numbers import TABLE_CELLS
    from repro.experiments.results import METHOD_COLUMNS, method_key, spec_method_fields

    for t, mode, label, _ in TABLE_CELLS:
        key = compare.method_of(t, mode, label)
        assert len(key) == len(METHOD_COLUMNS)
        group = next(g for g in registry.get(t).groups if (g.mode, g.label) == (mode, label))
        assert key == method_key(spec_method_fields(group.specs[0]))
    for tid in {k[0] for k in TABLE_CELLS} | {"tableS2"}:
        keys = [(g.mode, method_key(spec_method_fields(g.specs[0]))) for g in registry.get(tid).groups]
        assert len(keys) == len(set(keys)), tid
    # Table II and its legacy twin: same labels, different methods (the supervisor's mode)
    assert compare.method_of("table2", "hard", "bs + T_n=8") != compare.method_of("tableS2", "hard", "bs + T_n=8")
