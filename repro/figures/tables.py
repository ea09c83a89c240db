"""Table writers: tidy CSV (what CI compares), Markdown and LaTeX laid out like the paper, a rich table."""

from __future__ import annotations

import math
from pathlib import Path

from repro import runs
from repro.experiments.results import LEGEND, _fmt, cell_text, declared_seeds, legend, table_metrics  # noqa: F401
from repro.metrics import LABELS

METRIC_NAMES = LABELS  # metric -> its label (repro.metrics)
MODE_TITLES = {"easy": "Easy", "medium": "Medium", "hard": "Hard"}
CSV_FLOAT = "%.6f"


def layout(art, df):
    """(methods, [(mode, metric, {method: row or None})]) in the paper's row/column order."""
    methods = list(dict.fromkeys(g.label for g in art.groups))
    modes = list(dict.fromkeys(g.mode for g in art.groups))
    rows = []
    for mode in modes:
        for metric in table_metrics(art):
            cells = {}
            for m in methods:
                hit = df[(df["mode"] == mode) & (df.method == m) & (df.metric == metric)]
                cells[m] = None if hit.empty else hit.iloc[0]
            rows.append((mode, metric, cells))
    return methods, rows


def markdown(art, df, missing=()) -> str:
    methods, rows = layout(art, df)
    n = declared_seeds(art)
    lines = [f"# {art.paper.split(',')[0]}: {art.title}", "", legend(art), "",
             "| Mode | Metric | " + " | ".join(methods) + " |",
             "|---|---|" + "---|" * len(methods)]
    for mode, metric, cells in rows:
        lines.append(f"| {MODE_TITLES.get(mode, mode)} | {METRIC_NAMES[metric]} | "
                     + " | ".join(cell_text(cells[m], n.get((mode, m))) for m in methods) + " |")
    if missing:
        lines += ["", f"Missing runs ({len(missing)}): " + ", ".join(missing)]
    return "\n".join(lines) + "\n"


def latex(art, df) -> str:
    methods, rows = layout(art, df)
    esc = {"w_c": r"$w_c$", "T_n": r"$T_n$"}

    def head(m):
        for k, v in esc.items():
            m = m.replace(k, v)
        return m.replace("=", " = ")

    out = [r"\begin{tabular}{c|c|" + "c|" * (len(methods) - 1) + "c}", r"\hline",
           "Scenarios & Metrics & " + " & ".join(head(m) for m in methods) + r" \\ \hline"]
    for mode, metric, cells in rows:
        vals = []
        for m in methods:
            r = cells[m]
            if r is None or r.n_seeds == 0 or math.isnan(r["mean"]):
                vals.append("-")
            elif not math.isnan(r.upper_bound_0_events):
                vals.append(f"{_fmt(r['mean'])} {{\\scriptsize ($\\leq$ {_fmt(r.upper_bound_0_events)})}}")
            elif math.isnan(r.ci_low):
                vals.append(_fmt(r["mean"]))
            else:
                vals.append(f"{_fmt(r['mean'])} {{\\scriptsize [{_fmt(r.ci_low)}, {_fmt(r.ci_high)}]}}")
        out.append(f"{MODE_TITLES.get(mode, mode)} & {METRIC_NAMES[metric]} & " + " & ".join(vals)
                   + r" \\ \hline")
    out.append(r"\end{tabular}")
    return "\n".join(out) + "\n"


def rich_table(art, df):
    from rich.table import Table

    methods, rows = layout(art, df)
    n = declared_seeds(art)
    t = Table("Mode", "Metric", *methods, title=f"{art.id}: {art.title}")
    for mode, metric, cells in rows:
        t.add_row(MODE_TITLES.get(mode, mode), METRIC_NAMES[metric],
                  *(cell_text(cells[m], n.get((mode, m))) for m in methods))
    return t


def write(art, df, out: Path, missing=(), markdown=markdown, latex=latex) -> list[Path]:
    """The table's csv, md and tex (``markdown`` / ``latex``: another layout's writers, e.g. the aggregates')."""
    out.mkdir(parents=True, exist_ok=True)
    csv, md, tex = (out / f"{art.id}.{ext}" for ext in ("csv", "md", "tex"))
    runs.atomic_write_text(csv, df.to_csv(index=False, float_format=CSV_FLOAT, lineterminator="\n"))
    runs.atomic_write_text(md, markdown(art, df, missing))
    runs.atomic_write_text(tex, latex(art, df))
    return [csv, md, tex]
