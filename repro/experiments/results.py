"""The numbers behind every figure and table, from the run cache only (pandas + numpy, no torch).

Curves (evaluation reward, training speed) follow the authors' plot script: one value per evaluation
epoch per seed, a trailing mean over the current and up to 9 previous epochs, then mean +- population std
over seeds. Training speed is first averaged over each 200-episode epoch of train.csv.gz (one point per
evaluation epoch, on the same x axis), then smoothed the same way.

Table cells pool the 30 test episodes of each seed (DECISIONS.md §2): the mean with a 95 % hierarchical
bootstrap CI (seeds resampled, then episodes within each drawn seed), the per-seed means, and how many seeds
played distinct test episodes: seeds whose episodes are identical are one sample (counted and resampled
once). A collision rate with no collision also reports its exact one-sided 95 % upper bound. Table II's
decision time comes from the dedicated timing pass (``repro.experiments.decision_time``; timing.json), never
from the test episodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from repro.experiments import registry
from repro.experiments.cache import Cache
from repro.experiments.errors import MissingRunsError, NotBuildableError
from repro.experiments.specs import default_data_dir, get_budget
from repro.metrics import RATE_METRICS, TEST_METRICS, TIMING_METRICS  # the one metric table
from repro.runs import EVALS_CSV, TRAIN_CSV, RunRecord, RunStatus

SMOOTH_WINDOW = 10
CURVE_COLUMNS = ["panel", "series", "epoch", "mean", "std", "n_seeds"]
METHOD_COLUMNS = ("algo", "variant", "reward", "w_c", "tn", "supervisor_mode", "stored_action", "lanes",
                  "curriculum")
"""The columns that say which method a table row is, from its runs' config (the scorecard joins on them)."""
TABLE_COLUMNS = ["mode", "method", *METHOD_COLUMNS, "metric", "mean", "ci_low", "ci_high", "upper_bound_0_events",
                 "n_seeds", "n_distinct_seed_outcomes", "n_episodes", "seed_means"]
SEED_MEAN_FORMAT = "%.6f"


@dataclass
class Found:
    """Runs of an artifact found in the cache: group -> records, and what is missing (by spec name)."""

    records: dict = field(default_factory=dict)  # (mode, label) -> list[RunRecord]
    missing: list[str] = field(default_factory=list)
    total: int = 0


def sweep_command(artifact_id: str, budget: str, data_dir=None) -> str:
    """The command that makes an artifact's runs, repeating the budget and the data directory it was given
    (when not the default)."""
    cmd = f"repro sweep {artifact_id}" + ("" if get_budget(budget).name == "full" else f" --budget {budget}")
    if data_dir is not None and Path(data_dir).resolve() != _default_or_none(budget):
        cmd += f" --data-dir {data_dir}"
    return cmd


def _default_or_none(budget: str) -> Path | None:
    from repro.paths import NoDataError

    try:
        return default_data_dir(budget).resolve()
    except NoDataError:  # an installed copy without a checkout: every data directory was given
        return None


def find_runs(art: registry.Artifact, budget="full", data_dir=None, allow_partial=False,
              need=RunStatus.COMPLETE, running: bool | None = None, cache: Cache | None = None) -> Found:
    """Look up every group's runs; raise ``MissingRunsError`` unless all are there or ``allow_partial``.

    ``need``: ``RunStatus.TRAINED`` for training curves, ``COMPLETE`` (trained and tested) for tables.  ``running``:
    also return unfinished runs for curves (default: with ``allow_partial``, to watch a sweep); numbers
    that are committed (scorecard, tolerance checks) pass False so they depend on finished runs only.  ``cache``:
    the data directory's index, when the caller looks up several artifacts (read once).
    """
    if running is None:
        running = allow_partial
    data_dir = Path(data_dir) if data_dir is not None else default_data_dir(budget)
    cache = cache or Cache(data_dir)
    out = Found()
    ok = {RunStatus.COMPLETE} if need == RunStatus.COMPLETE else {RunStatus.COMPLETE, RunStatus.TRAINED}
    for g in art.groups:
        recs = []
        for spec in g.specs:
            spec = spec.with_budget(budget)
            out.total += 1
            r = cache.find_intact(spec)
            if r is not None and (r.status in ok or (running and need != RunStatus.COMPLETE)):
                recs.append(r)
            if r is None or r.status not in ok:
                out.missing.append(spec.name)
        out.records[(g.mode, g.label)] = recs
    if out.missing and not allow_partial:
        if art.source == "not_buildable":
            raise NotBuildableError(f"{art.id}: {len(out.missing)} of {out.total} runs missing and {art.reason}")
        raise MissingRunsError(art.id, out.missing, out.total, sweep_command(art.id, budget, data_dir), data_dir)
    return out


# --- curves -------------------------------------------------------------------------------------
def eval_curve(rec: RunRecord):
    """(epoch, mean evaluation return) of one run: the mean of the evaluation episodes at each epoch."""
    import numpy as np

    ev = rec.evals()
    if ev.empty:
        return np.array([], dtype=int), np.array([])
    every = int(rec.config.get("eval_every") or 200)
    g = ev.groupby("train_episode", sort=True)["return"].mean()
    return (g.index.to_numpy() // every).astype(int), g.to_numpy(dtype=float)


def speed_curve(rec: RunRecord):
    """(epoch, mean training avg_speed per epoch of ``eval_every`` episodes) of one run."""
    from repro.stats import epoch_means

    tr = rec.train_log(["episode", "avg_speed"])
    return epoch_means(tr["episode"].to_numpy(), tr["avg_speed"].to_numpy(),
                       int(rec.config.get("eval_every") or 200))


CURVES = {"eval_return": eval_curve, "train_speed": speed_curve}
"""A curve artifact's metric -> its per-run curve."""
CURVE_FILES = {"eval_return": EVALS_CSV, "train_speed": TRAIN_CSV}
"""A curve artifact's metric -> the run file its curve is read from."""
_RUN_CURVES: dict = {}  # (metric, file path, its length and CRC-32, eval_every) -> (epochs, values)


def _curve_key(rec: RunRecord, metric: str):
    import zlib

    try:
        raw = (rec.path / CURVE_FILES[metric]).read_bytes()
    except OSError:
        return None
    return metric, str(rec.path / CURVE_FILES[metric]), len(raw), zlib.crc32(raw), rec.config.get("eval_every")


def run_curve(rec: RunRecord, metric: str):
    """(epoch, value) of one run's curve of ``metric`` (:data:`CURVES`), its file checked against the run contract;
    drawn once per process for the same file bytes (:func:`prefetch_curves` draws many at once)."""
    key = _curve_key(rec, metric)
    if key is None or key not in _RUN_CURVES:
        curve = CURVES[metric](rec)  # a missing or damaged file raises here, naming it
        if key is not None:
            _RUN_CURVES[key] = curve
        return curve
    return _RUN_CURVES[key]


def _curve_in_worker(job):
    """A worker process's :func:`run_curve` (None for a damaged file: the caller's own read reports it)."""
    from repro.errors import DamagedFileError

    run_id, path, manifest, metric = job
    rec = RunRecord(run_id, Path(path), manifest)
    try:
        return _curve_key(rec, metric), CURVES[metric](rec)
    except DamagedFileError:
        return None


def prefetch_curves(records, metric: str, workers: int | None = None) -> None:
    """Compute the curves of many runs in worker processes (:func:`repro.runs.in_worker_processes`) for
    :func:`run_curve` to find: reading and checking a training log (gunzip, parse, every value) is most of a curve
    figure's or the claims ledger's time, and only the small curve comes back."""
    from repro.runs import in_worker_processes

    jobs = [(r.run_id, str(r.path), r.manifest, metric) for r in records
            if (r.path / CURVE_FILES[metric]).is_file()]
    for done in in_worker_processes(_curve_in_worker, jobs, min_jobs_per_worker=4, workers=workers):
        if done is not None and done[0] is not None:
            _RUN_CURVES[done[0]] = done[1]


def curve_frame(art: registry.Artifact, found: Found):
    """Long frame panel/series/epoch/mean/std/n_seeds: smoothed per seed, mean +- std over seeds."""
    import numpy as np
    import pandas as pd

    from repro.stats import smoothed_band

    prefetch_curves([r for recs in found.records.values() for r in recs], art.metric)
    parts = []
    for g in art.groups:
        curves = [run_curve(r, art.metric) for r in found.records.get((g.mode, g.label), [])]
        curves = [c for c in curves if len(c[1])]
        if not curves:
            continue
        n = min(len(c[1]) for c in curves)
        mean, std = smoothed_band([c[1][:n] for c in curves], SMOOTH_WINDOW)
        parts.append(pd.DataFrame({"panel": g.mode, "series": g.label, "epoch": curves[0][0][:n],
                                   "mean": mean, "std": std, "n_seeds": len(curves)}))
    if not parts:
        return pd.DataFrame(columns=CURVE_COLUMNS)
    df = pd.concat(parts, ignore_index=True)
    df["epoch"] = df["epoch"].astype(np.int64)
    return df[CURVE_COLUMNS]


# --- tables -------------------------------------------------------------------------------------
def table_metrics(art: registry.Artifact) -> tuple[str, ...]:
    return ("collision_rate", "avg_speed", "decision_time_ms", "decision_time_per_sim_step") \
        if art.id in ("table2", "tableS2") else ("collision_rate", "avg_speed")


def distinct_seed_tests(tests) -> list:
    """The test frames of the seeds that played distinct test episodes (first of each identical set)."""
    from repro.runs import TEST_COLUMNS
    from repro.stats import distinct_outcomes

    def outcome(t):  # a column's bytes when numeric (every test column is), else its text
        return tuple(t[c].to_numpy().tobytes() if t[c].dtype.kind in "biuf" else tuple(t[c].astype(str))
                     for c in TEST_COLUMNS if c in t.columns)

    return [tests[i] for i in distinct_outcomes([outcome(t) for t in tests])]


def table_frame(art: registry.Artifact, found: Found, n_boot: int = 10_000):
    """Long frame of :data:`TABLE_COLUMNS` in declaration order."""
    import numpy as np
    import pandas as pd

    from repro.runs import read_timing
    from repro.stats import percentile_interval, pooled_mean, zero_event_upper_bound

    rows = []
    for g in art.groups:
        recs = found.records.get((g.mode, g.label), [])
        if art.test_set == "power":  # a run whose power test is not cached yet is not in the cell
            recs = [r for r in recs if r.power_episodes() is not None]
        tests = [r.power_episodes() if art.test_set == "power" else r.test_episodes() for r in recs]
        distinct = distinct_seed_tests(tests)
        for metric in table_metrics(art):
            row = {"mode": g.mode, "method": g.label, **spec_method_fields(g.specs[0]), "metric": metric,
                   "mean": np.nan, "ci_low": np.nan,
                   "ci_high": np.nan, "upper_bound_0_events": np.nan, "n_seeds": len(recs),
                   "n_distinct_seed_outcomes": len(distinct), "n_episodes": 0, "seed_means": ""}
            if metric in TIMING_METRICS:
                if g.specs[0].config.tn is None:
                    continue  # no supervisor, no decision time ("-" in the paper)
                vals = [(read_timing(r.path).get("decision_time") or {}).get(TIMING_METRICS[metric])
                        for r in recs]
                vals = [v for v in vals if v is not None]
                row.update(n_seeds=len(vals), n_distinct_seed_outcomes=len(vals),
                           seed_means=";".join(SEED_MEAN_FORMAT % v for v in vals))
                if vals:  # a machine-dependent median: no interval
                    row["mean"] = float(np.median(vals))
            else:
                col = TEST_METRICS[metric]
                groups = [t[col].to_numpy(dtype=float) for t in distinct]
                row.update(seed_means=";".join(SEED_MEAN_FORMAT % t[col].to_numpy(dtype=float).mean()
                                               for t in tests),
                           n_episodes=int(sum(x.size for x in groups)))
                if groups:
                    boot = method_bootstrap(bootstrap_key(metric, [r.run_id for r in recs]), groups, n_boot)
                    row["mean"] = pooled_mean(groups)
                    row["ci_low"], row["ci_high"] = percentile_interval(boot)
                    if metric in RATE_METRICS and row["mean"] == 0.0:
                        row["upper_bound_0_events"] = zero_event_upper_bound(row["n_episodes"])
            rows.append(row)
    return pd.DataFrame(rows, columns=TABLE_COLUMNS)


def method_fields(config, curriculum: bool | None = None) -> dict:
    """:data:`METHOD_COLUMNS` of a run config (a config dataclass or a manifest's dict): what the method is, without
    its seed; fields an algorithm's config does not have are empty (a supervisor's fields only with a horizon).
    ``curriculum``: whether it starts from a parent run (default: the config's ``init_from`` says; a declared
    spec's parent is the spec's, not its config's)."""
    get = config.get if isinstance(config, dict) else (lambda k, d=None: getattr(config, k, d))
    supervised = get("tn") is not None
    return {"algo": get("algo", ""), "variant": get("variant", "") or "", "reward": get("reward", "") or "",
            "w_c": get("w_c"), "tn": get("tn"), "supervisor_mode": (get("supervisor_mode", "paper") or "paper")
            if supervised else "", "stored_action": (get("stored_action", "") or "") if supervised else "",
            "lanes": get("lanes", 1) or 1,
            "curriculum": get("init_from") is not None if curriculum is None else bool(curriculum)}


def spec_method_fields(spec) -> dict:
    """:func:`method_fields` of a declared run."""
    return method_fields(spec.config, curriculum=spec.parent is not None)


def method_key(fields: dict) -> tuple:
    """A method's identity as a join key: its :data:`METHOD_COLUMNS` in order (NaN-free: None and "" as "")."""
    import math

    return tuple("" if v is None or (isinstance(v, float) and math.isnan(v)) else v
                 for v in (fields[c] for c in METHOD_COLUMNS))


def bootstrap_key(statistic: str, run_ids) -> str:
    """The name of a method's bootstrap distribution: its statistic and its runs (the generator's seed is its
    CRC-32), so a table cell and every claim on the same runs and statistic see the same draws."""
    return f"{statistic}:{','.join(run_ids)}"


_BOOTSTRAPS: dict = {}


def method_bootstrap(key: str, groups, n_boot: int = 10_000):
    """The two-level bootstrap distribution (DECISIONS.md §2, :func:`repro.stats.hierarchical_bootstrap_means`)
    of one method's pooled mean over ``groups`` (its seeds' episode values), seeded by ``key``
    (:func:`bootstrap_key`); drawn once per process for the same key and values."""
    import zlib

    import numpy as np

    from repro.stats import hierarchical_bootstrap_means

    arrays = [np.ascontiguousarray(g, dtype=float) for g in groups]
    memo = (key, n_boot, tuple(a.size for a in arrays), zlib.crc32(b"".join(a.tobytes() for a in arrays)))
    if memo not in _BOOTSTRAPS:
        _BOOTSTRAPS[memo] = hierarchical_bootstrap_means(arrays, n_boot, seed=zlib.crc32(key.encode()))
    return _BOOTSTRAPS[memo]


# --- one table cell as text (tables, scorecard) -------------------------------------------------------
LEGEND = ("Mean over seeds x 30 test episodes, [95 % hierarchical bootstrap CI] (seeds resampled, then episodes "
          "within each drawn seed). (≤ u): no collision in the cell's n episodes, u = 1 - 0.05^(1/n) its exact "
          "one-sided 95 % upper bound. Seeds that played identical test episodes count once ('k of n seeds "
          "distinct'). Decision time: median of the runs' medians per supervisor call in a dedicated timing "
          "pass, and its ratio to one simulator step timed in the same pass.")


def legend(art) -> str:
    """The legend of a table's cells: the paper's 30 test episodes, or the high-power set's."""
    return LEGEND if art.test_set == "paper" else LEGEND.replace(
        "30 test episodes", "the high-power test set's 500 episodes (DECISIONS.md §2; seeds disjoint from the paper's)")


def _fmt(x: float) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.2f}"


def cell_text(row, declared: int | None = None, with_ci: bool = True) -> str:
    """One table cell: mean [CI] or mean (≤ upper bound), with how many seeds it rests on when that is fewer
    than ``declared`` or when some seeds played identical episodes."""
    if row is None:
        return "–"
    mean = row["mean"] if hasattr(row, "iloc") else row.mean  # a frame's iloc row (Series.mean is a method)
    if row.n_seeds == 0 or math.isnan(mean):
        return "missing"
    text = _fmt(mean)
    upper = getattr(row, "upper_bound_0_events", math.nan)
    if with_ci and not math.isnan(upper):
        text += f" (≤ {_fmt(upper)})"
    elif with_ci and not math.isnan(row.ci_low):
        text += f" [{_fmt(row.ci_low)}, {_fmt(row.ci_high)}]"
    if declared is not None and row.n_seeds < declared:
        text += f" ({row.n_seeds}/{declared} seeds)"
    if getattr(row, "n_distinct_seed_outcomes", row.n_seeds) < row.n_seeds:
        text += f" ({row.n_distinct_seed_outcomes} of {row.n_seeds} seeds distinct)"
    return text


def declared_seeds(art) -> dict:
    """(mode, method) -> number of runs declared for the cell."""
    return {(g.mode, g.label): len(g.specs) for g in art.groups}
