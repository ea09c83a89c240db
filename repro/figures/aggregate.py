"""Aggregate comparisons over runs (``metric = "aggregate"`` artifacts: tableS4, figS4), rliable-style.

A run's score on a metric is its mean over its 30 test episodes (collision rate, average speed, test
return).  Per density, and over all densities (stratified by density), every method gets the interquartile
mean of its runs' scores with a 95 % stratified bootstrap CI, and the artifact's ``reference`` method (bs +
T_n = 8) the probability of improvement over each other method, P(reference better than method), with its
CI: "better" is a lower collision rate, a higher speed, a higher return (:mod:`repro.stats`).
"""

from __future__ import annotations

import math
from pathlib import Path

from repro import metrics, stats
from repro.figures import tables
from repro.figures.tables import MODE_TITLES

METRICS = ("collision_rate", "avg_speed", "return")
COLUMN = {m: metrics.METRICS[m].column for m in METRICS}  # test.csv column
BETTER = {m: float(metrics.METRICS[m].better) for m in METRICS}  # sign that makes "higher" better
NAMES = {m: metrics.METRICS[m].label for m in METRICS}
ALL = "all"  # the row pooling every density (stratified by density)
FRAME_COLUMNS = ["mode", "method", "metric", "statistic", "estimate", "ci_low", "ci_high", "n_runs"]
IQM, POI = "iqm", "p_improvement"


def run_scores(records, metric: str):
    """One score per run: the mean of ``metric`` over the run's test episodes."""
    import numpy as np

    return np.array([float(r.test_episodes()[COLUMN[metric]].astype(float).mean()) for r in records])


def aggregate_frame(art, found, n_boot: int = stats.N_BOOT):
    """Long frame mode/method/metric/statistic/estimate/ci_low/ci_high/n_runs: an "iqm" row per (density or
    "all", metric, method), then a "p_improvement" row per other method (P(reference better than it))."""
    import pandas as pd

    methods = list(dict.fromkeys(g.label for g in art.groups))
    modes = list(dict.fromkeys(g.mode for g in art.groups))
    others = [m for m in methods if m != art.reference]
    rows = []
    for metric in METRICS:
        scores = {(g.mode, g.label): run_scores(found.records.get((g.mode, g.label), []), metric) for g in art.groups}
        for mode in modes + [ALL]:
            tasks = {m: [scores[(d, m)] for d in (modes if mode == ALL else [mode])] for m in methods}
            for m in methods:
                rows.append(_row(mode, m, metric, IQM, tasks[m], None, n_boot))
            for m in others:
                rows.append(_row(mode, m, metric, POI, tasks[art.reference], tasks[m], n_boot))
    return pd.DataFrame(rows, columns=FRAME_COLUMNS)


def _row(mode, method, metric, statistic, x, y, n_boot) -> dict:
    """One frame row: the IQM of the run scores ``x`` (one array per density), or P(x better than y)."""
    n_runs = sum(s.size for s in (x if y is None else y))
    if any(s.size == 0 for s in x + (y or [])):
        est = lo = hi = math.nan
    elif statistic == IQM:
        est, lo, hi = stats.stratified_bootstrap("iqm", x, n_boot=n_boot)
    else:
        sign = BETTER[metric]
        est, lo, hi = stats.stratified_bootstrap("probability_of_improvement", [sign * s for s in x],
                                                     [sign * s for s in y], n_boot=n_boot)
    return {"mode": mode, "method": method, "metric": metric, "statistic": statistic, "estimate": est,
            "ci_low": lo, "ci_high": hi, "n_runs": n_runs}


# --- the table ------------------------------------------------------------------------------------
def _fmt(x) -> str:
    return "–" if x is None or math.isnan(x) else f"{x:.2f}"


def _cell(row) -> str:
    if row is None or math.isnan(row.estimate):
        return "missing"
    return f"{_fmt(row.estimate)} [{_fmt(row.ci_low)}, {_fmt(row.ci_high)}]"


def layout(art, df):
    """(column headers, [(mode, metric, [cell row or None per column])]): the IQM of every method, then
    P(reference better than each other method)."""
    methods = list(dict.fromkeys(g.label for g in art.groups))
    others = [m for m in methods if m != art.reference]
    columns = [(m, IQM) for m in methods] + [(m, POI) for m in others]
    heads = [f"IQM {m}" for m in methods] + [f"P({art.reference} better than {m})" for m in others]
    rows = []
    for mode in dict.fromkeys(df["mode"]):
        for metric in METRICS:
            cells = []
            for m, stat in columns:
                hit = df[(df["mode"] == mode) & (df.method == m) & (df.metric == metric) & (df.statistic == stat)]
                cells.append(None if hit.empty else hit.iloc[0])
            rows.append((mode, metric, cells))
    return heads, rows


def _title(mode: str) -> str:
    return "All (stratified)" if mode == ALL else MODE_TITLES.get(mode, mode)


def markdown(art, df, missing=()) -> str:
    heads, rows = layout(art, df)
    per_density = df[(df.statistic == IQM) & (df["mode"] != ALL)]
    n = int(per_density.n_runs.max()) if len(per_density) else 0
    lines = [f"# {art.id}: {art.title}", "",
             f"Interquartile mean over runs (up to {n} per density; a run's score = its mean over 30 test "
             "episodes) and the probability of improvement (a lower collision rate, a higher speed or return is "
             "better; ties count 1/2), [95 % stratified bootstrap CI] (runs resampled within each density, "
             f"{stats.N_BOOT:,} resamples); rliable, Agarwal et al. 2021.", "",
             "| Density | Metric | " + " | ".join(heads) + " |", "|---|---|" + "---|" * len(heads)]
    for mode, metric, cells in rows:
        lines.append(f"| {_title(mode)} | {NAMES[metric]} | " + " | ".join(_cell(c) for c in cells) + " |")
    if missing:
        lines += ["", f"Missing runs ({len(missing)}): " + ", ".join(missing)]
    return "\n".join(lines) + "\n"


def latex(art, df) -> str:
    heads, rows = layout(art, df)
    heads = [h.replace("T_n", "$T_n$").replace("=", " = ") for h in heads]
    out = [r"\begin{tabular}{c|c|" + "c|" * (len(heads) - 1) + "c}", r"\hline",
           "Scenarios & Metrics & " + " & ".join(heads) + r" \\ \hline"]
    for mode, metric, cells in rows:
        vals = ["-" if c is None or math.isnan(c.estimate)
                else f"{_fmt(c.estimate)} {{\\scriptsize [{_fmt(c.ci_low)}, {_fmt(c.ci_high)}]}}" for c in cells]
        out.append(f"{_title(mode)} & {NAMES[metric]} & " + " & ".join(vals) + r" \\ \hline")
    out.append(r"\end{tabular}")
    return "\n".join(out) + "\n"


def rich_table(art, df):
    from rich.table import Table

    heads, rows = layout(art, df)
    t = Table("Density", "Metric", *heads, title=f"{art.id}: {art.title}")
    for mode, metric, cells in rows:
        t.add_row(_title(mode), NAMES[metric], *(_cell(c) for c in cells))
    return t


def write(art, df, out: Path, missing=()) -> list[Path]:
    return tables.write(art, df, out, missing, markdown=markdown, latex=latex)


# --- the figure -----------------------------------------------------------------------------------
def draw(art, df, plt):
    """rliable's interval plot: a row per density (and "all"), a column per metric with each method's IQM and
    CI, and a last column with P(reference better than each method) per metric (0.5: no difference)."""
    from repro.figures.style import palette

    colors = palette(10)
    color = {g.label: colors[g.color if g.color is not None else 0] for g in art.groups}
    modes = list(dict.fromkeys(df["mode"]))
    methods = list(dict.fromkeys(g.label for g in art.groups))
    others = [m for m in methods if m != art.reference]
    fig, axes = plt.subplots(len(modes), len(METRICS) + 1, figsize=(22, 2.2 + 2.0 * len(modes)), squeeze=False)
    for r, mode in enumerate(modes):
        sub = df[df["mode"] == mode]
        for c, metric in enumerate(METRICS):
            s = sub[(sub.metric == metric) & (sub.statistic == IQM)].set_index("method")
            _intervals(axes[r][c], [(m, s.loc[m] if m in s.index else None, color[m]) for m in methods])
            if r == 0:
                axes[r][c].set_title(f"IQM {NAMES[metric]}", fontsize=14)
        ax = axes[r][-1]
        s = sub[sub.statistic == POI]
        entries = [(f"{m}: {NAMES[metric].split(' (')[0]}", _pick(s, m, metric), color[m])
                   for metric in METRICS for m in others]
        _intervals(ax, entries)
        ax.axvline(0.5, color="0.4", ls=":", lw=1)
        ax.set_xlim(-0.03, 1.03)
        if r == 0:
            ax.set_title(f"P({art.reference} better)", fontsize=14)
        axes[r][0].set_ylabel(_title(mode), fontsize=14)
    fig.tight_layout()
    return fig


def _pick(frame, method, metric):
    hit = frame[(frame.method == method) & (frame.metric == metric)]
    return None if hit.empty else hit.iloc[0]


def _intervals(ax, entries) -> None:
    """Horizontal CI bars with a tick at the estimate, top to bottom in ``entries`` order."""
    from matplotlib.ticker import MaxNLocator

    n = len(entries)
    for i, (_, row, c) in enumerate(entries):
        y = n - 1 - i
        if row is None or math.isnan(row.estimate):
            # Say so: an empty row would read as a zero-width interval.
            ax.text(0.01, y, "not run yet", transform=ax.get_yaxis_transform(), va="center", fontsize=9,
                    color="0.45", style="italic")
            continue
        ax.barh(y, row.ci_high - row.ci_low, left=row.ci_low, height=0.6, color=c, alpha=0.75)
        ax.vlines(row.estimate, y - 0.3, y + 0.3, color="k", lw=1.5)
        # The dot keeps a zero-width interval (e.g. IQM collision rate 0 [0, 0]) visible.
        ax.plot(row.estimate, y, "o", color=c, mec="k", mew=0.8, ms=5, zorder=3)
    ax.use_sticky_edges = False  # bars pin the axis to 0, which would cut the dot of an estimate at 0 in half
    ax.margins(x=0.04)
    ax.xaxis.set_major_locator(MaxNLocator(nbins=6))
    ax.set_yticks(range(n))
    ax.set_yticklabels([e[0] for e in reversed(entries)], fontsize=10)
    ax.tick_params(axis="x", labelsize=11)
    ax.grid(axis="y", visible=False)
