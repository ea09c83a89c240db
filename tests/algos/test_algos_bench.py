"""The training benchmark's row format (tiny run; no timing assertions)."""

import io

from rich.console import Console

from repro.algos.bench import bench_train, print_train


def test_bench_train_rows():
    rows = bench_train(["easy"], [None], episodes=10)
    assert len(rows) == 1
    r = rows[0]
    assert {"mode", "tn", "episodes_per_s", "projected_full_run_min"} <= set(r)
    assert r["mode"] == "easy" and r["tn"] is None and r["episodes_per_s"] > 0
    assert r["projected_full_run_min"] > 0
    buf = io.StringIO()
    print_train(rows, Console(file=buf, width=200))
    assert "easy" in buf.getvalue()


def test_bench_train_ratios_and_the_free_supervisor_floor():
    rows = bench_train(["easy"], [None, 3], episodes=6)
    base, sup = rows
    assert base["ratio_vs_unsupervised"] == 1.0 and base["supervisor_time_s"] is None
    assert base["ratio_without_supervisor"] == 1.0
    # the supervised row: its decision time is part of its wall time, and taking it out lowers the ratio
    assert 0 < sup["supervisor_time_s"] < sup["wall_time_s"]
    expected = ((sup["wall_time_s"] - sup["supervisor_time_s"]) / 6) / (base["wall_time_s"] / 6)
    assert sup["ratio_without_supervisor"] == round(expected, 3)
    assert sup["ratio_without_supervisor"] < sup["ratio_vs_unsupervised"] + 1e-3  # (both rounded to 3 places)
