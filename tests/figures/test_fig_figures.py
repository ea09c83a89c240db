"""Figures and tables from fake caches: data, layout files, errors, determinism, speed."""

import dataclasses
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from repro import figures
from repro.experiments import registry
from repro.experiments.cache import Cache
from repro.experiments.errors import MissingRunsError, NotBuildableError
from repro.stats import trailing_mean

from helpers.fake_trainer import fake_cache

RUN_ARTIFACTS = [a for a, art in registry.ARTIFACTS.items() if art.source == "runs"]
# the scene figures replay a trained policy (model.pt), which a fake run has not: tests/figures/test_fig_scenes.py
# (and Fig. 6 its supervisor's margins); the claims ledger is a table of its own (tests/experiments/test_exp_claims.py)
FAKE_BUILDABLE = [a for a in RUN_ARTIFACTS if registry.get(a).metric not in ("scene", "conflict", "margins", "claims")]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    d = tmp_path_factory.mktemp("cache")
    fake_cache(d, RUN_ARTIFACTS, budget="smoke")
    return d


def test_fig3_is_the_merging_cost(tmp_path):
    from repro.sim.road import MERGE_END, MERGE_START
    from repro.sim.rules import merging_cost

    paths = figures.figure(3, out=tmp_path)
    assert [p.name for p in paths] == ["fig03.png", "fig03.pdf", "fig03.csv"]
    df = pd.read_csv(tmp_path / "fig03.csv")
    assert df.distance_m.iloc[0] == 0 and df.distance_m.iloc[-1] == MERGE_END - MERGE_START
    np.testing.assert_allclose(df.r_m, [merging_cost(x) for x in df.x_m], atol=1e-6)
    assert df.r_m.iloc[-1] == pytest.approx(-1.0) and df.r_m.iloc[0] > -0.01


def test_missing_runs_name_the_runs_and_the_command(tmp_path):
    data = tmp_path / "data"
    (data / "runs").mkdir(parents=True)  # an empty run cache
    with pytest.raises(MissingRunsError) as e:
        figures.figure(8, data_dir=data, out=tmp_path)
    msg = str(e.value)
    assert "\n" not in msg
    assert "18 of 18 runs missing" in msg and "ma2c-easy-local-wc200-s0" in msg
    assert msg.endswith(f"make them with: repro sweep fig8 --data-dir {data}")  # the data directory it was given
    assert e.value.exit_code == 2
    with pytest.raises(MissingRunsError, match=rf"repro sweep table1 --budget smoke --data-dir {data}$"):
        figures.table(1, budget="smoke", data_dir=data, out=tmp_path)
    assert not (tmp_path / "fig08.png").exists()


def test_allow_partial_draws_what_exists(tmp_path):
    fake_cache(tmp_path / "data", ["fig9"], budget="smoke", missing=("ma2c-hard-local-wc200-s0",),
               partial=("ma2c-hard-local-wc200-s2021-cur",))
    with pytest.raises(MissingRunsError, match="2 of 6 runs missing"):
        figures.figure(9, budget="smoke", data_dir=tmp_path / "data", out=tmp_path)
    built = figures.figure(9, budget="smoke", data_dir=tmp_path / "data", out=tmp_path, allow_partial=True)
    assert sorted(built.missing) == ["ma2c-hard-local-wc200-s0", "ma2c-hard-local-wc200-s2021-cur"]
    df = pd.read_csv(tmp_path / "fig09.csv")
    assert set(df.groupby("series").n_seeds.first()) == {2, 3}  # the half-trained run is drawn too
    status = {s.id: s.status for s in figures.figure_list("smoke", tmp_path / "data")}
    assert status["fig9"] == "partial 4 of 6"
    assert status["fig8"] == "partial 5 of 18"  # fig9 shares its Medium parents and Hard-from-scratch runs


def test_unbuildable_figures(tmp_path, cache, monkeypatch):
    unbuildable = dataclasses.replace(registry.get("fig13"), source="not_buildable", reason="not built yet")
    monkeypatch.setattr(registry, "ARTIFACTS", {**registry.ARTIFACTS, "fig13": unbuildable})
    with pytest.raises(NotBuildableError, match="not built yet"):
        figures.figure(13, data_dir=cache, out=tmp_path)


@pytest.mark.parametrize("aid", FAKE_BUILDABLE)
def test_every_artifact_builds_from_a_complete_cache(aid, cache, tmp_path):
    art = registry.get(aid)
    built = figures.build(aid, budget="smoke", data_dir=cache, out=tmp_path)
    assert built.missing == [] and all(p.exists() for p in built)
    stem = figures.stem(art)
    df = pd.read_csv(tmp_path / f"{stem}.csv")
    if art.metric == "aggregate":
        assert set(df.method) == {g.label for g in art.groups} and df.estimate.notna().all()
        iqm = df[df.statistic == "iqm"]
        (seeds_per_cell,) = {len(g.specs) for g in art.groups}  # tableS4: 10 seeds, tableS5: the paper's 3
        assert (iqm.n_runs == np.where(iqm["mode"] == "all", 3, 1) * seeds_per_cell).all()  # x 1 or 3 densities
        assert set(df[df.statistic == "p_improvement"].method) == {g.label for g in art.groups} - {art.reference}
    if art.kind == "table":
        assert {p.suffix for p in built} == {".csv", ".md", ".tex"}
        if art.metric == "leaderboard":  # the declared methods, then the cache's other algorithms
            declared = df.set_index(["mode", "method"]).loc[[(g.mode, g.label) for g in art.groups]]
            assert (declared.n_seeds == [len(g.specs) for g in art.groups]).all()
            assert (declared.n_episodes == declared.n_seeds * (500 if art.test_set == "power" else 30)).all()
            return
        assert set(df.method) == {g.label for g in art.groups}
        if art.metric != "aggregate":
            seeds = {(g.mode, g.label): len(g.specs) for g in art.groups}
            assert (df.n_seeds == [seeds[k] for k in zip(df["mode"], df.method, strict=True)]).all()
            tested = ~df.metric.str.startswith("decision_time")  # timing cells come from timing.json
            per_seed = 500 if art.test_set == "power" else 30  # the high-power set's episodes, or the paper's
            assert (df.n_episodes[tested] == per_seed * df.n_seeds[tested]).all()
        md = (tmp_path / f"{stem}.md").read_text()
        assert all(g.label in md for g in art.groups) and "missing" not in md.lower()
        assert "\\begin{tabular}" in (tmp_path / f"{stem}.tex").read_text()
    elif art.metric in ("eval_return", "train_speed"):
        assert {p.suffix for p in built} == {".png", ".pdf", ".csv"}
        assert set(zip(df.panel, df.series, strict=True)) == {(g.mode, g.label) for g in art.groups}
        seeds = {(g.mode, g.label): len(g.specs) for g in art.groups}
        assert (df.n_seeds == [seeds[k] for k in zip(df.panel, df.series, strict=True)]).all()


def test_curve_numbers(cache, tmp_path):
    """fig8's csv = per-seed mean evaluation return per epoch, trailing 10-mean, mean/std over seeds."""
    figures.figure(8, budget="smoke", data_dir=cache, out=tmp_path)
    df = pd.read_csv(tmp_path / "fig08.csv")
    art = registry.get("fig8")
    g = next(g for g in art.groups if g.mode == "hard" and "global" in g.label)
    c = Cache(cache)
    per_seed = []
    for s in g.specs:
        ev = c.find(s.with_budget("smoke")).evals()
        per_seed.append(trailing_mean(ev.groupby("train_episode")["return"].mean().to_numpy()))
    got = df[(df.panel == "hard") & (df.series == g.label)]
    np.testing.assert_allclose(got["mean"], np.mean(per_seed, axis=0), atol=1e-5)
    np.testing.assert_allclose(got["std"], np.std(per_seed, axis=0), atol=1e-5)
    assert list(got.epoch) == [1, 2]


def test_speed_curve_uses_epoch_means(cache, tmp_path):
    figures.figure(10, budget="smoke", data_dir=cache, out=tmp_path)
    df = pd.read_csv(tmp_path / "fig10.csv")
    g = registry.get("fig10").groups[0]
    c = Cache(cache)
    per_seed = []
    for s in g.specs:
        tr = c.find(s.with_budget("smoke")).train_log()
        per_seed.append(trailing_mean(tr.groupby(tr.episode // 200).avg_speed.mean().to_numpy()))
    np.testing.assert_allclose(df[df.series == g.label]["mean"], np.mean(per_seed, axis=0), atol=1e-5)


def test_table_numbers(cache, tmp_path):
    figures.table(1, budget="smoke", data_dir=cache, out=tmp_path, show=False)
    df = pd.read_csv(tmp_path / "table1.csv")
    c = Cache(cache)
    g = next(g for g in registry.get("table1").groups if g.label == "w_c=10")
    tests = pd.concat([c.find(s.with_budget("smoke")).test_episodes() for s in g.specs])
    row = df[(df.method == "w_c=10") & (df.metric == "collision_rate")].iloc[0]
    assert row["mean"] == pytest.approx(tests.crashed.mean(), abs=1e-6)
    assert row.ci_low <= row["mean"] <= row.ci_high
    speed = df[(df.method == "w_c=10") & (df.metric == "avg_speed")].iloc[0]
    assert speed["mean"] == pytest.approx(tests.avg_speed.mean(), abs=1e-6)


def test_aggregate_numbers(cache, tmp_path):
    """tableS4 (= figS4's csv): the IQM of the runs' test means and P(bs + T_n=8 better), from the cache."""
    from repro import stats

    figures.table("tableS4", budget="smoke", data_dir=cache, out=tmp_path, show=False)
    df = pd.read_csv(tmp_path / "tableS4.csv")
    c = Cache(cache)
    groups = {(g.mode, g.label): g.specs for g in registry.get("tableS4").groups}

    def scores(mode, label, col):
        return np.array([c.find(s.with_budget("smoke")).test_episodes()[col].mean() for s in groups[(mode, label)]])

    def row(mode, method, metric, stat):
        return df[(df["mode"] == mode) & (df.method == method) & (df.metric == metric) & (df.statistic == stat)].iloc[0]

    r = row("hard", "MAPPO", "avg_speed", "iqm")
    assert r.estimate == pytest.approx(stats.iqm([scores("hard", "MAPPO", "avg_speed")]), abs=1e-6)
    assert r.ci_low <= r.estimate <= r.ci_high and r.n_runs == 10
    ours, theirs = scores("easy", "bs + T_n=8", "crashed"), scores("easy", "MAA2C", "crashed")
    p = row("easy", "MAA2C", "collision_rate", "p_improvement")
    assert p.estimate == pytest.approx(stats.probability_of_improvement([-ours], [-theirs]), abs=1e-6)  # lower wins
    pooled = [scores(m, "MAACKTR", "return") for m in ("easy", "medium", "hard")]
    assert row("all", "MAACKTR", "return", "iqm").estimate == pytest.approx(stats.iqm(pooled), abs=1e-6)
    md = (tmp_path / "tableS4.md").read_text()
    assert "| All (stratified) | test return |" in md and "P(bs + T_n=8 better than MAPPO)" in md
    built = figures.figure("figS4", budget="smoke", data_dir=cache, out=tmp_path / "fig")
    assert [p.name for p in built] == ["figS4.png", "figS4.pdf", "figS4.csv"]
    pd.testing.assert_frame_equal(pd.read_csv(built[-1]), df)


def test_aggregate_plot_says_which_methods_have_not_run(cache, tmp_path):
    """figS4 without a method's runs labels its rows 'not run yet' (an empty row reads as a 0-width interval)."""
    from repro.figures import aggregate as aggregate_fig
    from repro.figures.style import paper_style

    figures.table("tableS4", budget="smoke", data_dir=cache, out=tmp_path, show=False)
    df = pd.read_csv(tmp_path / "tableS4.csv")

    def labelled(frame):
        with paper_style() as plt:
            fig = aggregate_fig.draw(registry.get("tableS4"), frame, plt)
            texts = [t.get_text() for ax in fig.axes for t in ax.texts]
            plt.close(fig)
        return texts.count("not run yet")

    assert labelled(df) == 0
    n_modes = df["mode"].nunique()
    # MAPPO gone: its IQM row in 3 metric panels and its 3 P rows, per density
    assert labelled(df[df.method != "MAPPO"]) == 6 * n_modes


def test_table2_decision_time_only_with_supervisor(cache, tmp_path):
    figures.table(2, budget="smoke", data_dir=cache, out=tmp_path, show=False)
    df = pd.read_csv(tmp_path / "table2.csv")
    assert set(df[df.metric == "decision_time_ms"].method) == {f"bs + T_n={t}" for t in registry.T_N}
    assert "| Hard | decision time (ms) | – |" in (tmp_path / "table2.md").read_text()


def test_rendering_is_deterministic(cache, tmp_path):
    for out in ("a", "b"):
        figures.figure(9, budget="smoke", data_dir=cache, out=tmp_path / out)
        figures.table(3, budget="smoke", data_dir=cache, out=tmp_path / out, show=False)
    for name in ("fig09.png", "fig09.pdf", "fig09.csv", "table3.csv", "table3.md", "table3.tex"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_figure_list(cache, tmp_path):
    status = {s.id: s for s in figures.figure_list("smoke", cache)}
    assert status["fig3"].status == "analytic"
    assert status["fig16"].total == 18  # bs, bs + T_n=8 x 3 modes x 3 seeds (Hard's parents: the Medium runs)
    assert all(status[a].status == "complete" for a in RUN_ARTIFACTS)
    assert status["fig11"].total == 81 and status["fig9"].total == 6
    empty = {s.id: s.status for s in figures.figure_list("full", tmp_path)}
    assert empty["table2"] == "not run (0 of 81)"


def test_policy_figure(cache, tmp_path):
    built = figures.figure(15, budget="smoke", data_dir=cache, out=tmp_path)
    assert (tmp_path / "fig15.png").exists() and built.missing == []
    rec = Cache(cache).find(registry.get("fig15").specs()[0].with_budget("smoke"))
    (rec.path / "policy_episode.csv").rename(rec.path / "moved.csv")
    try:
        with pytest.raises(MissingRunsError, match="policy_episode.csv"):
            figures.figure(15, budget="smoke", data_dir=cache, out=tmp_path)
    finally:
        (rec.path / "moved.csv").rename(rec.path / "policy_episode.csv")


def test_a_figure_is_torch_free(cache, tmp_path):
    # drawing never imports torch (a figure from a fresh clone takes seconds: benchmarks/test_bench_figures.py)
    code = ("import sys; from repro.figures import figure; "
            f"figure(11, budget='smoke', data_dir={str(cache)!r}, out={str(tmp_path)!r}); "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False"]
