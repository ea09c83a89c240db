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
