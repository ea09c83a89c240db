"""``repro bench sim``: the backends on the same seeded episodes, in one process, on one core.

Two references for the fast backend: the ``highway`` backend (highway-env 1.12.1 classes with their hot
geometry and physics rewritten on Python floats), and the stock highway-env reference of
:mod:`repro.sim.highway_stock` (highway-env's own numpy code paths and pandas observation, configured to
the authors' fork: what "highway-env" costs as shipped).
"""

from __future__ import annotations

import time

import numpy as np

from repro.sim import make_env, make_vec_env
from repro.sim.rules import IDLE


def _run_episodes(env, seeds) -> int:
    steps = 0
    for seed in seeds:
        env.reset(seed=int(seed))
        idle = np.full(env.n_cav, IDLE)
        done = False
        while not done:
            _, _, done, _, _ = env.step(idle)
            steps += 1
    return steps


def _advance_episodes(env, seeds) -> int:
    """``_run_episodes`` through ``advance`` (the training loop's step: no info dict)."""
    steps = 0
    for seed in seeds:
        env.reset(seed=int(seed))
        idle = np.full(env.n_cav, IDLE)
        while not env.advance(idle).terminated:
            steps += 1
        steps += 1
    return steps


def _rate(fn, min_seconds: float) -> float:
    """Calls ``fn`` (returning a count) until ``min_seconds`` have passed; count per second."""
    count, t0 = 0, time.perf_counter()
    while True:
        count += fn()
        elapsed = time.perf_counter() - t0
        if elapsed >= min_seconds:
            return count / elapsed


def bench_sim(mode: str = "hard", episodes: int = 3, min_seconds: float = 2.0, n_envs: int = 256,
              stock_episodes: int | None = None) -> dict:
    """Policy steps/s of the highway, stock highway-env and fast backends (all-IDLE CAVs, seeds
    0..episodes-1; the slow stock reference runs the first ``stock_episodes`` of them, default
    min(episodes, 3)), the fast backend's single env through ``step`` (with its info dict) and through
    ``advance`` (the training loop's step), its batched throughput, resets/s, and the numba load/compile
    time (paid once per machine: kernels are cached)."""
    from repro.sim.highway_stock import StockHighwayMergeEnv

    seeds = np.arange(episodes)
    t0 = time.perf_counter()
    fast = make_env(mode, backend="fast")
    _run_episodes(fast, seeds[:1])
    compile_s = time.perf_counter() - t0

    highway = make_env(mode, backend="highway")
    _run_episodes(highway, seeds[:1])  # warm-up (imports, first-call costs)
    t0 = time.perf_counter()
    hw_steps = _run_episodes(highway, seeds)
    highway_rate = hw_steps / (time.perf_counter() - t0)

    stock_episodes = min(episodes, 3) if stock_episodes is None else max(1, min(int(stock_episodes), episodes))
    stock = StockHighwayMergeEnv(mode)
    stock.reset(seed=0)
    stock.step(np.full(stock.n_cav, IDLE))  # warm-up (pandas' first-call costs)
    t0 = time.perf_counter()
    stock_steps = _run_episodes(stock, seeds[:stock_episodes])
    stock_rate = stock_steps / (time.perf_counter() - t0)

    fast_rate = _rate(lambda: _run_episodes(fast, seeds), min_seconds)
    advance_rate = _rate(lambda: _advance_episodes(fast, seeds), min_seconds)
    resets = _rate(lambda: sum(fast.reset(seed=int(s)) is not None for s in range(100)), min_seconds / 2)

    vec = make_vec_env(n_envs, mode)
    vec.reset(seed=0)
    idle = np.full((n_envs, vec.max_cav), IDLE)
    vec.step(idle)
    batched_rate = _rate(lambda: (vec.step(idle), n_envs)[1], min_seconds)
    return {
        "mode": mode,
        "episodes": int(episodes),
        "highway_policy_steps": int(hw_steps),
        "highway_steps_per_s": highway_rate,
        "fast_steps_per_s": fast_rate,
        "fast_advance_steps_per_s": advance_rate,
        "fast_batched_steps_per_s": batched_rate,
        "batch_size": n_envs,
        "stock_episodes": int(stock_episodes),
        "highway_stock_policy_steps": int(stock_steps),
        "highway_stock_steps_per_s": stock_rate,
        "ratio": batched_rate / highway_rate,
        "ratio_single_env": fast_rate / highway_rate,
        "ratio_vs_stock": batched_rate / stock_rate,
        "ratio_single_vs_stock": fast_rate / stock_rate,
        "ratio_advance_vs_stock": advance_rate / stock_rate,
        "fast_resets_per_s": resets,
        "numba_load_or_compile_s": compile_s,
    }


def print_sim(r: dict, console) -> None:
    from rich.table import Table

    t = Table(title=f"simulator, {r['mode']} scene, one core, all-IDLE CAVs")
    t.add_column("measure")
    t.add_column("value", justify="right")
    t.add_row("stock highway-env reference (pandas observation), policy steps/s",
              f"{r['highway_stock_steps_per_s']:,.1f}")
    t.add_row("highway backend, policy steps/s", f"{r['highway_steps_per_s']:,.1f}")
    t.add_row("fast backend, single env, policy steps/s", f"{r['fast_steps_per_s']:,.0f}")
    t.add_row("fast backend, single env without info dicts (advance), policy steps/s",
              f"{r['fast_advance_steps_per_s']:,.0f}")
    t.add_row(f"fast backend, batched ({r['batch_size']} envs), policy steps/s",
              f"{r['fast_batched_steps_per_s']:,.0f}")
    t.add_row("ratio batched / stock highway-env", f"{r['ratio_vs_stock']:,.0f}x")
    t.add_row("ratio single env / stock highway-env", f"{r['ratio_single_vs_stock']:,.0f}x")
    t.add_row("ratio single env (advance) / stock highway-env", f"{r['ratio_advance_vs_stock']:,.0f}x")
    t.add_row("ratio batched / highway backend", f"{r['ratio']:,.0f}x")
    t.add_row("ratio single env / highway backend", f"{r['ratio_single_env']:,.0f}x")
    t.add_row("fast resets/s", f"{r['fast_resets_per_s']:,.0f}")
    t.add_row("numba load/compile (once per machine), s", f"{r['numba_load_or_compile_s']:.2f}")
    console.print(t)
