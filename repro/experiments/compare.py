"""The scorecard: every number the paper reports beside ours, and every claim of the paper scored, by the verdict
rules of DECISIONS.md §7 (fixed before the numbers were seen).

Table cells: ours = mean over seeds x the paper's 30 test episodes with a 95 % hierarchical bootstrap CI (the cell
format of ``repro.experiments.results.cell_text``); ``consistent`` when the paper's value lies inside our CI
widened by sqrt(2) about our mean (the paper prints no intervals: its sampling noise taken equal to ours) plus half
the paper's last printed digit, else ``outside`` with the signed difference. A cell without collisions has the
interval [0, sqrt(2) u], u its exact one-sided upper bound. Decision times are reported in ms and as a ratio to
one simulator step, never judged against the paper's milliseconds (another machine). Claims: the ledger of
``repro.experiments.claims`` (paper_figures/claims.csv), decided on the high-power test set where they are about
test metrics.

The file may begin with a hand-written reproduction summary (everything before :data:`SUMMARY_END`) and end in a
hand-written discussion (everything from :data:`DISCUSSION_MARKER` on): both are kept when the scorecard between
them is regenerated.
"""

from __future__ import annotations

import math
from pathlib import Path

from repro.experiments import registry
from repro.experiments.paper_numbers import NOTES, PRINTED_DECIMALS, TABLE_CELLS
from repro.experiments.specs import SEEDS, default_data_dir
from repro.metrics import LABELS
from repro.runs import RunStatus

DISCUSSION_MARKER = "<!-- Discussion: written by hand; `repro compare` regenerates only what is above. -->"
SUMMARY_END = "<!-- End of the hand-written summary; `repro compare` regenerates what follows up to the discussion. -->"
METRIC = LABELS  # metric -> its label (repro.metrics)
CONSISTENT, OUTSIDE, NOT_JUDGED, NOT_RUN = "consistent", "outside", "not judged (machine)", "not run yet"
CELL_VERDICTS = (CONSISTENT, OUTSIDE, NOT_JUDGED, NOT_RUN)


def table_results(data_dir: Path, budget: str = "full") -> dict:
    """(table, mode, method key, metric) -> (row of the generated table, seeds declared for the cell): keyed by the
    row's structured method columns (:func:`repro.experiments.results.method_key`), not its label."""
    from repro.experiments.results import METHOD_COLUMNS, declared_seeds, find_runs, method_key, table_frame
    from repro.runs import POWER_CSV, TEST_CSV, prefetch_run_files

    out = {}
    tables = [registry.get(tid) for tid in ("table1", "table2", "table3", "tableS2")]
    found = {art.id: find_runs(art, budget, data_dir, allow_partial=True, need=RunStatus.COMPLETE) for art in tables}
    prefetch_run_files((r, POWER_CSV if art.test_set == "power" else TEST_CSV)
                       for art in tables for recs in found[art.id].records.values() for r in recs)
    for art in tables:
        tid = art.id
        df = table_frame(art, found[tid])  # the tables' own rows, so the CIs agree
        declared = declared_seeds(art)
        for row in df.itertuples(index=False):
            key = method_key({c: getattr(row, c) for c in METHOD_COLUMNS})
            out[(tid, row.mode, key, row.metric)] = (row, declared[(row.mode, row.method)])
    return out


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


def consistency_interval(row, rounding: float) -> tuple[float, float]:
    """A table row's interval for the paper's value (:func:`repro.stats.consistency_interval`)."""
    from repro.stats import consistency_interval as rule

    return rule(row.mean, row.ci_low, row.ci_high, getattr(row, "upper_bound_0_events", math.nan), rounding)


def rounding_of(key) -> float:
    """Half the paper's last printed digit of a cell (a printed 0 has the table's two decimals)."""
    return 0.5 * 10.0 ** -PRINTED_DECIMALS.get(key, 2)


def cell_verdict(metric: str, paper: float, row, declared: int = len(SEEDS), rounding: float = 0.005,
                 ratio=None) -> tuple[str, str, str, str]:
    """(ours, widened interval, ours - paper, verdict) strings for one table cell; ``ratio``: a decision-time
    cell's row of the ratio to one simulator step."""
    from repro.experiments.results import cell_text

    if row is None or row.n_seeds == 0 or math.isnan(row.mean):
        return "–", "", "", NOT_RUN
    if metric == "decision_time_ms":
        times = f"{row.mean:.3f} ms" + (f" ({ratio.mean:.2f} x one simulator step)"
                                        if ratio is not None and not math.isnan(ratio.mean) else "")
        return times, "", "", NOT_JUDGED
    lo, hi = consistency_interval(row, rounding)
    verdict = CONSISTENT if lo <= paper <= hi else f"**{OUTSIDE}**"
    return cell_text(row, declared), f"[{lo:.3f}, {hi:.3f}]", f"{row.mean - paper:+.2f}", verdict


def method_of(table: str, mode: str, label: str) -> tuple:
    """The structured method key of a paper cell's row: the method the table's artifact declares under the paper's
    row label (the paper prints labels; the join is on what the runs are)."""
    from repro.experiments.results import method_key, spec_method_fields

    for g in registry.get(table).groups:
        if (g.mode, g.label) == (mode, label):
            return method_key(spec_method_fields(g.specs[0]))
    raise KeyError((table, mode, label))


def _cell(results: dict, key, table: str | None = None):
    """(row, declared, rounding, ratio row) of the paper's table cell ``key`` for :func:`cell_verdict`, our row
    taken from ``table`` (default: the paper's own)."""
    t, mode, label, metric = key
    t = table or t
    method = method_of(t, mode, label)
    row, declared = results.get((t, mode, method, metric), (None, len(SEEDS)))
    ratio = results.get((t, mode, method, "decision_time_per_sim_step"), (None,))[0]
    return row, declared, rounding_of(key), ratio


def _count(counts: dict, verdict: str) -> None:
    counts[next(k for k in CELL_VERDICTS if k in verdict)] += 1


def scorecard(data_dir: Path, budget: str = "full", ledger=None) -> str:
    """The scorecard's markdown; ``ledger`` (the claims frame) is computed from the cache unless given."""
    from repro.experiments import claims
    from repro.experiments.results import LEGEND

    results = table_results(data_dir, budget)
    ledger = claims.ledger_frame(data_dir, budget) if ledger is None else ledger
    lines = ["# Reproduction scorecard", "",
             "Generated by `repro compare` from the run cache; do not edit by hand (except the summary at the top",
             "and the discussion at the end).", ""]
    lines += headline_section(ledger)
    lines += [
             "Ours: " + LEGEND, "",
             "Verdicts (DECISIONS.md §7, fixed before the numbers were seen): a cell is **consistent** when the "
             "paper's value lies inside our 95 % CI widened by sqrt(2) about our mean (the paper prints no "
             "intervals; its sampling noise is taken equal to ours) plus half the paper's last printed digit; a "
             "cell without collisions has the interval [0, sqrt(2) u]. Otherwise **outside**, with the signed "
             "difference. Decision times are reported, not judged (another machine).", ""]
    counts = dict.fromkeys(CELL_VERDICTS, 0)
    for tid in ("table1", "table2", "table3"):
        art = registry.get(tid)
        lines += [f"## {art.paper.split(',')[0]}: {art.title}", "",
                  "| Mode | Metric | Method | Paper | Ours [95 % CI] | Widened interval | Ours - paper | Verdict |",
                  "|---|---|---|---|---|---|---|---|"]
        for key, paper in TABLE_CELLS.items():
            t, mode, method, metric = key
            if t != tid:
                continue
            ours, interval, diff, verdict = cell_verdict(metric, paper, *_cell(results, key))
            _count(counts, verdict)
            note = NOTES.get(key)
            lines.append(f"| {mode} | {METRIC[metric]} | {method} | {paper:g}{f' ({note})' if note else ''} "
                         f"| {ours} | {interval} | {diff} | {verdict} |")
        lines.append("")
    legacy = dict.fromkeys(CELL_VERDICTS, 0)
    lines += ["## Table II as coded (tableS2): the authors' supervisor", "",
              "The same cells with the supervisor as the authors coded it (`--supervisor-mode legacy`,",
              "docs/supervisor.md) beside ours with Algorithm 1; the verdict is the legacy cell's.", "",
              "| Mode | Metric | Method | Paper | Ours, Algorithm 1 | Ours, legacy [95 % CI] | Widened interval "
              "| Legacy - paper | Verdict |", "|---|---|---|---|---|---|---|---|---|"]
    for key, paper in TABLE_CELLS.items():
        t, mode, method, metric = key
        if t != "table2" or method == "bs":
            continue
        ours = cell_verdict(metric, paper, *_cell(results, key))[0]
        coded, interval, diff, verdict = cell_verdict(metric, paper, *_cell(results, key, table="tableS2"))
        _count(legacy, verdict)
        lines.append(f"| {mode} | {METRIC[metric]} | {method} | {paper:g} | {ours} | {coded} | {interval} | {diff} "
                     f"| {verdict} |")
    lines.append("")
    lines += claims_section(ledger)
    lines += ["## Summary", "",
              f"- table cells: {counts[CONSISTENT]} consistent, {counts[OUTSIDE]} outside, "
              f"{counts[NOT_JUDGED]} not judged (decision times), {counts[NOT_RUN]} not run yet",
              f"- Table II as coded (legacy supervisor): {legacy[CONSISTENT]} consistent, {legacy[OUTSIDE]} outside, "
              f"{legacy[NOT_JUDGED]} not judged, {legacy[NOT_RUN]} not run yet",
              f"- {claims.summary_line(ledger)}",
              "- not compared: Fig. 15 (qualitative policy snapshots), "
              "Fig. 16 (multi-lane: the paper gives no numbers)", ""]
    return "\n".join(lines)


def headline_section(ledger) -> list[str]:
    """The claims in brief: the verdict counts, then each headline claim in one line."""
    from repro.experiments import claims

    verdicts = claims.claim_verdicts(ledger)
    lines = ["## The claims in brief", "", f"{claims.summary_line(ledger)} (of {len(verdicts)}; details below).", ""]
    for c in claims.CLAIMS:
        if c.headline:
            parts = ledger[(ledger["claim"] == c.id) & (ledger["part"] == "whole")]
            cases = f" ({parts['reason'].iloc[0]})" if len(parts) else ""
            lines.append(f"- **{c.id}** {c.section}, \"{c.quote}\": **{verdicts[c.id]}**{cases}")
    return lines + [""]


def _num(x: float) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.4f}" if abs(x) < 0.1 else f"{x:.2f}"


def claims_section(ledger) -> list[str]:
    """The claims ledger as markdown: one line per claim, its parts in a table below."""
    from repro.experiments import claims

    verdicts = claims.claim_verdicts(ledger)
    lines = ["## Claims of §V and the conclusion (paper_figures/claims.csv)", "",
             "Every claim that compares methods or names a value, scored by DECISIONS.md §7: test metrics on the "
             "high-power test set (500 episodes per run with seeds disjoint from the paper's 30; the MPC 200) with "
             "the 95 % hierarchical bootstrap CI of the difference; curve claims on the figure's per-seed statistic "
             "(final smoothed point; mean over training for convergence speed and training speed) with Welch's 95 % "
             "t-interval; 'no collisions' with exact Clopper-Pearson bounds against 0.005. A claim over several cases "
             "holds when every case holds and fails when any fails.", "",
             "| Claim | § | The paper says | Test | Decided on | Cases | Verdict |", "|---|---|---|---|---|---|---|"]
    notes = {c.id: c.reason for c in claims.CLAIMS}
    for cid, g in ledger.groupby("claim", sort=False):
        first = g.iloc[0]
        test = first["test"].replace("_", " ") + (f" ({first['statistic']})" if first["statistic"] else "")
        if notes.get(cid) and first["test"] != "not_testable":
            test += f"; {notes[cid]}"
        verdict = verdicts[cid]
        whole = g[g["part"] == "whole"]
        cases = whole["reason"].iloc[0] if len(g) > 1 else "1" if first["test"] != "not_testable" else first["reason"]
        lines.append(f"| {cid} | {first['section']} | {first['quote']} | {test} | {first['test_set'] or '–'} "
                     f"| {cases} | {f'**{verdict}**' if verdict == claims.FAILS else verdict} |")
    lines += ["", "### The claims' parts", "",
              "| Claim | Case | Ours | 95 % interval | Claimed | Seeds | Episodes | Verdict |",
              "|---|---|---|---|---|---|---|---|"]
    for r in ledger[(ledger["part"] != "whole") & (ledger["test"] != "not_testable")].itertuples(index=False):
        lines.append(f"| {r.claim}.{r.part} | {r.case} | {_num(r.ours)} | [{_num(r.ci_low)}, {_num(r.ci_high)}] "
                     f"| {r.target} | {r.n_seeds} | {r.n_episodes} | {r.verdict} |")
    lines.append("")
    return lines


def compare(data_dir: Path | str | None = None, out: Path | str | None = None, budget: str = "full",
            claims_out: Path | str | None = None) -> Path:
    """Write the scorecard to ``out`` (default: the checkout's docs/reproduction.md) and return its path, and the
    claims ledger it renders to ``claims_out``/claims.csv when given; the data directory must hold a run cache."""
    from repro import paths
    from repro.experiments import claims
    from repro.runs import atomic_write_text

    data_dir = paths.cached_data_dir(data_dir if data_dir is not None else default_data_dir(budget))
    out = Path(out) if out is not None else paths.local("docs/reproduction.md")
    ledger = claims.ledger_frame(data_dir, budget)
    atomic_write_text(out, kept_summary(out) + scorecard(data_dir, budget, ledger) + kept_discussion(out))
    if claims_out is not None:
        claims.write(ledger, claims_out)
    return out


def kept_summary(path: Path) -> str:
    """The hand-written head of an existing scorecard file (up to and including :data:`SUMMARY_END`), or ''."""
    text = path.read_text() if path.is_file() else ""
    at = text.find(SUMMARY_END)
    return "" if at < 0 else text[:at + len(SUMMARY_END)] + "\n\n"


def kept_discussion(path: Path) -> str:
    """The hand-written tail of an existing scorecard file (from the marker on), or ''."""
    text = path.read_text() if path.is_file() else ""
    at = text.find(DISCUSSION_MARKER)
    return "" if at < 0 else "\n" + text[at:]
