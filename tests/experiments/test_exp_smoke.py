"""Real training through the sweep: a smoke cache for fig8 + table1 (slow), and the Ray executor (ray)."""

import pandas as pd
import pytest

from repro import figures, runs
from repro.experiments.specs import Budget
from repro.experiments.sweep import sweep

TINY = Budget("tiny", episodes=20, eval_every=10)


@pytest.mark.slow
def test_smoke_sweep_then_figure_and_table(tmp_path):
    data = tmp_path / "data"
    res = sweep(["fig8", "table1"], budget="smoke", jobs=2, data_dir=data, progress=False)
    assert res.ok and len(res.done) == 30
    built = figures.table(1, budget="smoke", data_dir=data, out=tmp_path / "out", show=False)
    df = pd.read_csv(built[0])
    assert (df.n_seeds == 3).all() and (df.n_episodes == 90).all()
    assert df[df.metric == "avg_speed"]["mean"].between(5, 35).all()
    figures.figure(8, budget="smoke", data_dir=data, out=tmp_path / "out")
    assert len(pd.read_csv(tmp_path / "out" / "fig08.csv")) == 6 * 2  # 6 curves x 2 evaluation epochs
    assert sweep(["fig8", "table1"], budget="smoke", jobs=2, data_dir=data, progress=False).done == []


@pytest.mark.ray
def test_ray_executor_two_run_sweep(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        res = sweep(["fig15"], budget=TINY, executor="ray", data_dir=tmp_path, progress=False)
    finally:
        ray.shutdown()
    assert res.ok and len(res.done) == 2  # the Hard bs + T_n=8 run and its Medium curriculum parent
    assert all(runs.is_complete(tmp_path / "runs" / rid) for rid in res.done)
    child = next(rid for rid in res.done if "-cur-" in rid)
    assert (tmp_path / "runs" / child / "policy_episode.csv").exists()
    built = figures.figure(15, budget=TINY, data_dir=tmp_path, out=tmp_path / "out")
    assert built[0].exists()
