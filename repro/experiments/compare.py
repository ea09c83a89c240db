"""The scorecard: every number the paper reports beside ours, flagged where it is outside the paper's noise.

Ours = mean over seeds x test episodes with a 95 % hierarchical bootstrap CI (tables; the cell format of
``repro.experiments.results.cell_text``), or the final point of the smoothed training curve (claims). A
difference is flagged when it exceeds the paper's own noise (collision rate 0.05, speed 1.5 m/s); decision
times are machine-dependent and never flagged. Cells whose runs are not cached say "not run yet"; cells with
only some seeds say how many, and cells whose seeds played identical test episodes say how many are distinct.

The file may end in a hand-written discussion: everything from :data:`DISCUSSION_MARKER` on is kept when
the scorecard above it is regenerated.
"""

from __future__ import annotations

import math
from pathlib import Path

from repro.experiments import registry
from repro.experiments.paper_numbers import CLAIMS, NOTES, TABLE_CELLS, TOLERANCE, Claim
from repro.experiments.specs import SEEDS, default_data_dir
from repro.runs import RunStatus

DISCUSSION_MARKER = "<!-- Discussion: written by hand; `repro compare` regenerates only what is above. -->"
METRIC = {"collision_rate": "collision rate", "avg_speed": "avg. speed (m/s)",
          "decision_time_ms": "decision time (ms)"}


def table_results(data_dir: Path, budget: str = "full") -> dict:
    """(table, mode, method, metric) -> (row of the generated table, seeds declared for the cell)."""
    from repro.experiments.results import declared_seeds, find_runs, table_frame

    out = {}
    for tid in ("table1", "table2", "table3", "tableS2"):
        art = registry.get(tid)
        found = find_runs(art, budget, data_dir, allow_partial=True, need=RunStatus.COMPLETE)
        df = table_frame(art, found)  # same bootstrap as the tables, so the CIs agree
        declared = declared_seeds(art)
        for row in df.itertuples(index=False):
            out[(tid, row.mode, row.method, row.metric)] = (row, declared[(row.mode, row.method)])
    return out


def curve_finals(data_dir: Path, budget: str = "full") -> dict:
    """(artifact, mode, series) -> (final smoothed mean, seeds, seeds declared) for the curve figures the
    claims use."""
    return curve_finals_for({c.artifact for c in CLAIMS}, data_dir, budget)


def curve_finals_for(artifact_ids, data_dir: Path, budget: str = "full") -> dict:
    from repro.experiments.results import curve_frame, declared_seeds, find_runs

    out = {}
    for aid in sorted(artifact_ids):
        art = registry.get(aid)
        declared = declared_seeds(art)
        df = curve_frame(art, find_runs(art, budget, data_dir, allow_partial=True, need=RunStatus.TRAINED,
                                        running=False))
        for (mode, series), g in df.groupby(["panel", "series"], sort=False):
            out[(aid, mode, series)] = (float(g["mean"].iloc[-1]), int(g["n_seeds"].iloc[-1]),
                                        declared[(mode, series)])
    return out


def _f(x, digits=2) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def cell_verdict(metric: str, paper: float, row, declared: int = len(SEEDS)) -> tuple[str, str, str]:
    """(ours, difference, verdict) strings for one table cell."""
    from repro.experiments.results import cell_text

    if row is None or row.n_seeds == 0 or math.isnan(row.mean):
        return "–", "", "not run yet"
    ours = cell_text(row, declared)
    diff = row.mean - paper
    tol = TOLERANCE[metric]
    if tol is None:
        verdict = "machine-dependent"
    elif abs(diff) > tol + 1e-12:
        verdict = f"**outside ±{tol:g}**"
    else:
        verdict = f"within ±{tol:g}"
    return ours, f"{diff:+.2f}", verdict


def claim_verdict(claim: Claim, finals: dict) -> tuple[str, str]:
    a = finals.get((claim.artifact, claim.mode, claim.series))
    b = finals.get((claim.artifact, claim.mode, claim.other)) if claim.other else None
    if a is None or (claim.kind == "greater" and b is None):
        return "–", "not run yet"
    # a curve short of the seeds its artifact declares says so (Fig. 13 declares 10, Fig. 11 three)
    short = [f for f in (a, b) if f is not None and f[1] < f[2]]
    note = f" ({short[0][1]}/{short[0][2]} seeds)" if short else ""
    if claim.kind == "approx":
        ok = abs(a[0] - claim.value) <= claim.tol
        return f"{_f(a[0])}{note}", ("holds" if ok else f"**fails** (off by {a[0] - claim.value:+.2f})")
    if claim.kind == "below":
        return f"{_f(a[0])}{note}", ("holds" if a[0] < claim.value else "**fails**")
    ok = a[0] > b[0]
    return f"{_f(a[0])} vs {_f(b[0])}{note}", ("holds" if ok else "**fails**")


def scorecard(data_dir: Path, budget: str = "full") -> str:
    from repro.experiments.results import LEGEND

    results = table_results(data_dir, budget)
    finals = curve_finals(data_dir, budget)
    lines = ["# Reproduction scorecard", "",
             "Generated by `repro compare` from the run cache; do not edit by hand (except the discussion at the",
             "end).", "",
             "Ours: " + LEGEND, "",
             "Flagged (**outside**) where |ours - paper| exceeds the paper's own noise: collision rate ±0.05,",
             "speed ±1.5 m/s. Decision times depend on the machine and are not flagged.", ""]
    counts = {"within": 0, "outside": 0, "not run yet": 0, "machine-dependent": 0}
    for tid in ("table1", "table2", "table3"):
        art = registry.get(tid)
        lines += [f"## {art.paper.split(',')[0]}: {art.title}", "",
                  "| Mode | Metric | Method | Paper | Ours [95 % CI] | Ours - paper | Verdict |",
                  "|---|---|---|---|---|---|---|"]
        for (t, mode, method, metric), paper in TABLE_CELLS.items():
            if t != tid:
                continue
            ours, diff, verdict = cell_verdict(metric, paper, *results.get((t, mode, method, metric), (None,)))
            counts[next(k for k in counts if k in verdict)] += 1
            note = NOTES.get((t, mode, method, metric))
            lines.append(f"| {mode} | {METRIC[metric]} | {method} | {paper:g}{f' ({note})' if note else ''} "
                         f"| {ours} | {diff} | {verdict} |")
        lines.append("")
    legacy = dict.fromkeys(counts, 0)
    lines += ["## Table II as coded (tableS2): the authors' supervisor", "",
              "The same cells with the supervisor as the authors coded it (`--supervisor-mode legacy`,",
              "docs/supervisor.md) beside ours with Algorithm 1; the verdict is the legacy cell's.", "",
              "| Mode | Metric | Method | Paper | Ours, Algorithm 1 | Ours, legacy [95 % CI] | Legacy - paper "
              "| Verdict |", "|---|---|---|---|---|---|---|---|"]
    for (t, mode, method, metric), paper in TABLE_CELLS.items():
        if t != "table2" or method == "bs":
            continue
        ours = cell_verdict(metric, paper, *results.get((t, mode, method, metric), (None,)))[0]
        coded, diff, verdict = cell_verdict(metric, paper, *results.get(("tableS2", mode, method, metric), (None,)))
        legacy[next(k for k in legacy if k in verdict)] += 1
        lines.append(f"| {mode} | {METRIC[metric]} | {method} | {paper:g} | {ours} | {coded} | {diff} | {verdict} |")
    lines.append("")
    lines += ["## Claims about the training curves", "",
              "Final point of the smoothed curve (trailing mean of the last 10 evaluation epochs, mean over",
              "seeds).",
              "", "| Figure | Claim | Ours | Verdict |", "|---|---|---|---|"]
    claim_counts = {"holds": 0, "fails": 0, "not run yet": 0}
    for c in CLAIMS:
        ours, verdict = claim_verdict(c, finals)
        claim_counts[next(k for k in claim_counts if k in verdict)] += 1
        lines.append(f"| {c.artifact} | {c.text} | {ours} | {verdict} |")
    lines += ["", "## Summary", "",
              f"- table cells: {counts['within']} within the paper's noise, {counts['outside']} outside, "
              f"{counts['machine-dependent']} machine-dependent, {counts['not run yet']} not run yet",
              f"- Table II as coded (legacy supervisor): {legacy['within']} within, {legacy['outside']} outside, "
              f"{legacy['machine-dependent']} machine-dependent, {legacy['not run yet']} not run yet",
              f"- claims: {claim_counts['holds']} hold, {claim_counts['fails']} fail, "
              f"{claim_counts['not run yet']} not run yet",
              "- not compared: Fig. 15 (qualitative policy snapshots), "
              "Fig. 16 (multi-lane: the paper gives no numbers)", ""]
    return "\n".join(lines)


def compare(data_dir: Path | str | None = None, out: Path | str | None = None, budget: str = "full") -> Path:
    """Write the scorecard to ``out`` (default: the checkout's docs/reproduction.md) and return its path; the
    data directory must hold a run cache."""
    from repro import paths
    from repro.runs import atomic_write_text

    data_dir = paths.cached_data_dir(data_dir if data_dir is not None else default_data_dir(budget))
    out = Path(out) if out is not None else paths.local("docs/reproduction.md")
    atomic_write_text(out, scorecard(data_dir, budget) + kept_discussion(out))
    return out


def kept_discussion(path: Path) -> str:
    """The hand-written tail of an existing scorecard file (from the marker on), or ''."""
    text = path.read_text() if path.is_file() else ""
    at = text.find(DISCUSSION_MARKER)
    return "" if at < 0 else "\n" + text[at:]
