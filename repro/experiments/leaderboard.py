"""The leaderboard: every algorithm with complete cached runs of a density, one row each, beside the paper's
proposed method (bs + T_n = 8), tested by the paper's protocol (DECISIONS.md §2).

The rows are the methods the ``leaderboard`` artifact declares (every algorithm of the table under the paper's
protocol: bs + T_n = 8, the MARL benchmarks, the MPC, a plugin's row) and then every other algorithm of the cache,
one row per configuration its complete runs share (seeds apart).  A declared algorithm none of whose declared runs
is cached shows the runs it has instead (a plugin trained with ``--episodes 20``, say), so an algorithm appears as
soon as its runs are tested.  Per row: collision rate, average speed and test return,
each the pooled mean over seeds x test episodes with its two-level bootstrap 95 % CI (as the tables); the IQM of
the runs' mean test returns with its stratified bootstrap CI; and P(improvement), the probability that a run of
the row scores a higher mean test return than a run of bs + T_n = 8, with its CI (rliable).
"""

from __future__ import annotations

import math
from pathlib import Path

from repro.experiments import registry
from repro.metrics import METRICS
from repro.runs import POWER_CSV, TEST_CSV, RunStatus

_METHOD = ("algo", "variant", "tn", "supervisor_mode")  # the method columns shown (of results.METHOD_COLUMNS)
COLUMNS = ["mode", "method", *_METHOD, "test_set", "n_seeds", "n_episodes",
           "collision_rate", "collision_ci_low", "collision_ci_high", "avg_speed", "speed_ci_low", "speed_ci_high",
           "return", "return_ci_low", "return_ci_high", "iqm_return", "iqm_ci_low", "iqm_ci_high",
           "p_improvement", "p_improvement_ci_low", "p_improvement_ci_high"]
TEST_SETS = {"paper": TEST_CSV, "power": POWER_CSV}
_METRICS = tuple((short, METRICS[name].column, name)  # (column prefix, test-episode column, metric)
                 for short, name in (("collision", "collision_rate"), ("speed", "avg_speed"), ("return", "return")))
_IGNORED = ("seed", "init_from")  # a method's runs differ in these (the curriculum parent is per seed)


def _others(data_dir: Path, mode: str, declared_algos: set) -> list[tuple[str, list]]:
    """(label, records) of every configuration, seeds apart, of the cache's complete single-lane runs of ``mode``
    whose algorithm the artifact does not declare."""
    from repro import algorithms
    from repro.experiments.cache import Cache

    groups: dict = {}
    for rec in Cache(data_dir).records.values():
        cfg = rec.config
        if (cfg.get("mode") != mode or cfg.get("algo") in declared_algos or cfg.get("lanes", 1) != 1
                or rec.status is not RunStatus.COMPLETE):
            continue
        key = tuple(sorted((k, repr(v)) for k, v in cfg.items() if k not in _IGNORED))
        groups.setdefault(key, []).append(rec)
    named: dict = {}
    for _, recs in sorted(groups.items()):
        algo = recs[0].config.get("algo", "?")
        try:
            label = algorithms.get(algo).label
        except ValueError:  # a plugin that is not installed here: its runs keep their name
            label = algo
        named.setdefault(label, []).append(sorted(recs, key=lambda r: r.config.get("seed", 0)))
    out = []
    for label, sets in named.items():
        for i, recs in enumerate(sets):  # several configurations of one algorithm: numbered in config order
            out.append((label if len(sets) == 1 else f"{label} ({i + 1})", recs))
    return out


def leaderboard_frame(data_dir: Path, mode: str, budget: str = "full", test_set: str = "paper",
                      n_boot: int = 10_000, artifact: str = "leaderboard"):
    """The leaderboard of ``mode`` (:data:`COLUMNS`), the declared methods first in their order."""
    import numpy as np
    import pandas as pd

    from repro import stats
    from repro.experiments.results import (
        bootstrap_key,
        distinct_seed_tests,
        find_runs,
        method_bootstrap,
        method_fields,
        spec_method_fields,
    )

    if test_set not in TEST_SETS:
        raise ValueError(f"unknown test set {test_set!r}; choose one of {', '.join(TEST_SETS)}")
    art = registry.get(artifact)
    found = find_runs(art, budget, data_dir, allow_partial=True, need=RunStatus.COMPLETE, running=False)
    group = {g.label: g for g in art.groups if g.mode == mode}
    rows = [(label, found.records.get((mode, label), [])) for label in group]
    rows.sort(key=lambda r: r[0] != art.reference)  # the reference first, then the declared order
    algo_of = {label: g.specs[0].config.algo for label, g in group.items()}
    # an algorithm whose declared runs are not cached (a plugin trained at another budget, say) shows the runs it has
    untested = {algo_of[label] for label, recs in rows if not recs}
    others = _others(Path(data_dir), mode, {s.config.algo for g in art.groups for s in g.specs} - untested)
    shown = {recs[0].config.get("algo") for _, recs in others}
    rows = [(label, recs) for label, recs in rows if recs or algo_of[label] not in shown] + others
    name = TEST_SETS[test_set]
    tests = {label: [r.read_file(name) for r in recs if (r.path / name).is_file()] for label, recs in rows}
    scores = {label: np.array([t["return"].to_numpy(dtype=float).mean() for t in ts]) for label, ts in tests.items()}
    ref = scores.get(art.reference, np.array([]))
    out = []
    for label, recs in rows:
        fields = method_fields(recs[0].config) if recs else spec_method_fields(group[label].specs[0])
        row = {"mode": mode, "method": label, **{c: fields[c] for c in _METHOD}, "test_set": test_set,
               "n_seeds": len(tests[label]), "n_episodes": 0}
        row.update({c: math.nan for c in COLUMNS if c not in row})
        distinct = distinct_seed_tests(tests[label])
        if distinct:
            ids = [r.run_id for r in recs if (r.path / name).is_file()]
            for short, col, statistic in _METRICS:
                groups = [t[col].to_numpy(dtype=float) for t in distinct]
                boot = method_bootstrap(bootstrap_key(f"{test_set}:{statistic}", ids), groups, n_boot)
                lo, hi = stats.percentile_interval(boot)
                row.update({statistic: stats.pooled_mean(groups), f"{short}_ci_low": lo, f"{short}_ci_high": hi})
            row["n_episodes"] = int(sum(t.shape[0] for t in distinct))
            row["iqm_return"], row["iqm_ci_low"], row["iqm_ci_high"] = stats.stratified_bootstrap(
                "iqm", [scores[label]], n_boot=n_boot)
            if label != art.reference and ref.size:
                row["p_improvement"], row["p_improvement_ci_low"], row["p_improvement_ci_high"] = \
                    stats.stratified_bootstrap("probability_of_improvement", [scores[label]], [ref], n_boot=n_boot)
        out.append(row)
    return pd.DataFrame(out, columns=COLUMNS)

