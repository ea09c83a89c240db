"""The numbers and verdicts docs/reproduction.md's hand-written text quotes are the committed artifacts'.

The Table III discussion is written by hand; its three tables (Table III, the probabilities of improvement, the end of
Fig. 13) are re-read here from paper_figures/table3.csv, tableS4.csv and fig13.csv, rounded as printed, so a
regenerated artifact with a stale discussion fails instead of leaving the verdict quoting old runs. Every other
hand-written section (the summary and every discussion) is checked by the generic rules at the end of this file."""

import csv
import math
import re
from pathlib import Path

import pytest

from repro.experiments import claims as claims_ledger
from repro.experiments.compare import DISCUSSION_MARKER, SUMMARY_END
from repro.experiments.paper_numbers import NOTES, TABLE_CELLS
from repro.experiments.results import METHOD_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## Discussion: Table III and Fig. 13-14"
NUM = r"-?\d+\.\d+"
TABLE3_CELL = re.compile(rf"^(?P<coll>{NUM})(?: \[(?P<lo>{NUM}), (?P<hi>{NUM})\]| \(≤ (?P<ub>{NUM})\))?"
                         rf" / (?P<speed>{NUM})")
CI_CELL = re.compile(rf"^(?P<est>{NUM}) \[(?P<lo>{NUM}), (?P<hi>{NUM})\]$")


def _section() -> str:
    text = (ROOT / "docs" / "reproduction.md").read_text()
    start = text.index(SECTION)
    end = text.find("\n## ", start + len(SECTION))
    return text[start:end if end != -1 else len(text)]


def _tables(section: str) -> dict[str, list[list[str]]]:
    """Markdown tables of the section, keyed by their header's first cell; rows as lists of cells."""
    tables, rows = {}, None
    for line in section.splitlines() + [""]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if rows is None:
                rows = [cells]
            elif not set("".join(cells)) <= set("-: "):
                rows.append(cells)
        elif rows is not None:
            tables[rows[0][0]] = rows
            rows = None
    return tables


def _method(doc_name: str) -> str:
    """'MAPPO, standard' / 'MPC (deterministic, 1 run)' / 'bs + T_n = 8' -> the artifacts' method name."""
    name = re.sub(r" \(.*\)$", "", doc_name).removesuffix(", standard")
    return name.replace(" = ", "=")


def _csv(name: str) -> list[dict]:
    with open(ROOT / "paper_figures" / name, newline="") as f:
        return list(csv.DictReader(f))


def _f(x: str, digits: int = 2) -> str:
    return f"{float(x):.{digits}f}"


TABLES = _tables(_section())


def test_the_discussion_has_its_three_tables():
    assert {"method", "density", "end of training"} <= set(TABLES), sorted(TABLES)


def test_table3_cells_are_table3_csv():
    rows = {(r["mode"], r["method"], r["metric"]): r for r in _csv("table3.csv")}
    header, *body = TABLES["method"]
    ran = {(mode, method) for mode, method, _ in rows if rows[(mode, method, "collision_rate")]["mean"]}
    quoted = {(c.split()[0].lower(), _method(cells[0])) for cells in body for c in header[1:]}
    assert ran <= quoted, f"table3.csv has results the discussion does not show: {sorted(ran - quoted)}"
    checked = 0
    for cells in body:
        method = _method(cells[0])
        for column, cell in zip(header[1:], cells[1:], strict=True):
            mode = column.split()[0].lower()
            coll, speed = rows[(mode, method, "collision_rate")], rows[(mode, method, "avg_speed")]
            if cell.startswith("not run yet"):
                assert coll["mean"] == "", f"{mode} {method}: the discussion says not run yet, table3.csv has runs"
                continue
            m = TABLE3_CELL.match(cell)
            assert m, f"{mode} {method}: cannot read {cell!r}"
            assert m["coll"] == _f(coll["mean"]) and m["speed"] == _f(speed["mean"]), (mode, method, cell)
            if m["lo"] is not None:
                assert (m["lo"], m["hi"]) == (_f(coll["ci_low"]), _f(coll["ci_high"])), (mode, method, cell)
            if m["ub"] is not None:
                assert m["ub"] == _f(coll["upper_bound_0_events"]), (mode, method, cell)
            if method != "MPC":  # "(10 seeds)" in the header, or "k/10 seeds" in a cell of a density still running
                seeds = re.search(r", (\d+)/\d+ seeds", cell) or re.search(r"\((\d+) seeds", column)
                assert seeds, f"{mode} {method}: neither {column!r} nor {cell!r} says how many seeds"
                assert coll["n_seeds"] == seeds[1], f"{mode} {method}: {coll['n_seeds']} seeds, discussion {seeds[1]}"
            checked += 1
    assert checked >= len(body)


def test_improvement_cells_are_tables4_csv():
    rows = {(r["mode"], r["method"], r["metric"], r["statistic"]): r for r in _csv("tableS4.csv")}
    header, *body = TABLES["density"]
    compared = {(mode, method) for mode, method, _, stat in rows if stat == "p_improvement"
                and rows[(mode, method, "return", "p_improvement")]["estimate"]}
    quoted = {(cells[0].lower(), _method(cells[1])) for cells in body}
    assert compared <= quoted, f"tableS4.csv has comparisons the discussion does not show: {sorted(compared - quoted)}"
    metrics = {"P, collision rate": "collision_rate", "P, avg. speed": "avg_speed", "P, test return": "return"}
    assert set(metrics) <= set(header), header
    for cells in body:
        mode, method = cells[0].lower(), _method(cells[1])
        for column, cell in zip(header, cells, strict=True):
            if column in metrics:
                row = rows[(mode, method, metrics[column], "p_improvement")]
                m = CI_CELL.match(cell)
                assert m, f"{mode} {method} {column}: cannot read {cell!r}"
                assert (m["est"], m["lo"], m["hi"]) == tuple(_f(row[k]) for k in ("estimate", "ci_low", "ci_high")), \
                    (mode, method, column, cell)
            elif column.startswith("IQM test return"):
                theirs, ours = (float(x) for x in cell.split(" vs "))
                assert f"{theirs:.1f}" == _f(rows[(mode, method, "return", "iqm")]["estimate"], 1), (mode, method, cell)
                assert f"{ours:.1f}" == _f(rows[(mode, "bs + T_n=8", "return", "iqm")]["estimate"], 1), (mode, cell)


@pytest.mark.parametrize("artifact", ["fig13"])
def test_end_of_training_cells_are_the_figure_csv(artifact):
    last = {}
    for r in _csv(f"{artifact}.csv"):
        key = (r["panel"], r["series"])
        if key not in last or int(r["epoch"]) > int(last[key]["epoch"]):
            last[key] = r
    header, *body = TABLES["end of training"]
    quoted = {(cells[0].split()[0].lower(), _method(c)) for cells in body for c in header[1:]}
    assert set(last) <= quoted, f"{artifact}.csv has curves the discussion does not show: {sorted(set(last) - quoted)}"
    for cells in body:
        mode = cells[0].split()[0].lower()
        for column, cell in zip(header[1:], cells[1:], strict=True):
            key = (mode, _method(column))
            if cell == "–":
                assert key not in last, f"{artifact} has {key}; the discussion has no number"
                continue
            assert cell == _f(last[key]["mean"], 1), (key, cell, last[key]["mean"])


# --- every hand-written section: its numbers and its claim verdicts -------------------------------------------------
#
# The hand-written parts of docs/reproduction.md are the reproduction summary (the file's head, up to
# compare.SUMMARY_END) and the discussions (from compare.DISCUSSION_MARKER on, one section per '## ' heading). Each
# declares where its numbers come from in HTML comments, which the rendered page does not show:
#
#     <!-- sources: table2.csv, fig11.csv, data/supervisor_alone.csv -->
#     <!-- constants: 0.005 (the §7 precision of "no collisions"); 0.2 (the control step, s) -->
#
# - Every decimal number of the section's prose (a number written with a decimal point, outside code spans, link
#   targets and comments) equals, at its printed precision and up to its sign, a value of one of its sources, a
#   number the paper prints (TABLE_CELLS, NOTES, the claims' quotes) or one of its declared constants. Integers
#   (seeds, T_n, episode, run and seed counts, section and figure numbers) are exempt: write a measured rate or mean
#   with its decimals.
# - Values of a source: every numeric cell (';'-separated lists such as seed_means included); of a curve CSV
#   (panel, series, epoch, mean, std) only the final smoothed point of each series, the statistic the text quotes;
#   a per-seed CSV (a `seed` column) also gives its means over seeds, grouped by its other non-decimal columns.
# - An estimate with its interval, `x [lo, hi]`, must be one row's: the three numbers, signs included, in one row of
#   a source (a table cell's mean and CI, a claim part's ours and CI, a tableS4 estimate and CI), so an interval
#   cannot pass on numbers that exist somewhere else in the file.
# - Every declared constant appears in the prose, with a reason; a source that does not exist fails.
# - A claim's verdict is cited as `ID: verdict` or `ID (what it says): verdict` (ID a claim, C17, or a part of one,
#   C6.14; the verdict as claims.csv spells it, optionally in bold): it must equal paper_figures/claims.csv's. A claim
#   id followed by a verdict in any other form ("C17 holds") fails, so no citation escapes the check.


VERDICT = "|".join(re.escape(v) for v in claims_ledger.VERDICTS)
CLAIM_ID = r"[A-Z]\d+[a-z]?(?:\.\d+)?"
CITED = re.compile(rf"\b(?P<id>{CLAIM_ID})(?: \([^()\n]*\))?: (?:\*\*)?(?P<verdict>{VERDICT})\b")
LOOSE = re.compile(rf"\b(?P<id>{CLAIM_ID})\b[*\s:=,-]{{0,6}}(?:is |was )?(?P<verdict>{VERDICT})\b")
DECIMAL = re.compile(r"(?<![\w.])\d+(?:\.\d+)+(?![\w])")
COMMENT = re.compile(r"<!--(.*?)-->", re.S)
DIRECTIVE = re.compile(r"^\s*(sources|constants):(.*)$", re.S)
CONSTANT = re.compile(r"^\s*(?P<value>\d+\.\d+) \((?P<reason>[^()]+)\)\s*$")
INTERVAL = re.compile(r"(?<![\w.])(-?\d+\.\d+) \[(-?\d+\.\d+), (-?\d+\.\d+)\]")
NOT_PROSE = re.compile(r"<!--.*?-->|`[^`\n]*`|\]\([^)\s]*\)", re.S)


def hand_written_sections(text: str) -> dict[str, str]:
    """The summary and each discussion section of the scorecard, by heading."""
    assert SUMMARY_END in text and DISCUSSION_MARKER in text, "the scorecard lost a hand-written part's marker"
    sections = {"summary": text[:text.index(SUMMARY_END)]}
    for chunk in re.split(r"(?m)^(?=## )", text[text.index(DISCUSSION_MARKER) + len(DISCUSSION_MARKER):]):
        if chunk.startswith("## "):
            sections[chunk.splitlines()[0]] = chunk
    return sections


def directives(section: str) -> tuple[list[str], dict[str, str]]:
    """(the declared sources, the declared constants -> their reasons) of a section's comments."""
    sources, constants = [], {}
    for body in COMMENT.findall(section):
        m = DIRECTIVE.match(body)
        if m and m[1] == "sources":
            sources += [s.strip() for s in m[2].split(",") if s.strip()]
        elif m:
            for item in m[2].split(";"):
                c = CONSTANT.match(item)
                assert c, f"constant {item.strip()!r}: write it as 'value (reason)'"
                constants[c["value"]] = c["reason"]
    return sources, constants


def _numbers(cell: str) -> list[float]:
    out = []
    for x in cell.split(";"):
        try:
            out.append(float(x))
        except ValueError:
            pass
    return [v for v in out if math.isfinite(v)]


def source_rows(name: str) -> list[list[float]]:
    """The rows of values a section may quote from one source file (rules above)."""
    path = ROOT / (name if "/" in name else f"paper_figures/{name}")
    assert path.is_file(), f"declared source {name} does not exist"
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if rows and {"panel", "series", "epoch", "mean"} <= set(rows[0]):
        last = {}
        for r in rows:
            key = (r["panel"], r["series"])
            if key not in last or int(r["epoch"]) > int(last[key]["epoch"]):
                last[key] = r
        rows = list(last.values())
    # a table's method columns say which method a row is (algo, w_c, tn, ...): identifiers, not results to quote
    out = [[v for c, cell in r.items() if cell and c not in METHOD_COLUMNS for v in _numbers(cell)] for r in rows]
    if rows and "seed" in rows[0]:
        decimal = [c for c in rows[0] if any("." in (r[c] or "") and _numbers(r[c]) for r in rows)]
        keys = [c for c in rows[0] if c not in set(decimal) | {"seed", "run_id"}]
        groups = {}
        for r in rows:
            groups.setdefault(tuple(r[c] for c in keys), []).append(r)
        for members in groups.values():
            means = [[_numbers(r[c])[0] for r in members if _numbers(r[c])] for c in decimal]
            out.append([sum(v) / len(v) for v in means if v])
    return out


def paper_values() -> list[float]:
    quoted = [c.quote for c in claims_ledger.CLAIMS] + list(NOTES.values())
    return list(TABLE_CELLS.values()) + [float(x) for q in quoted for x in DECIMAL.findall(q) if x.count(".") == 1]


def prose(section: str) -> str:
    return NOT_PROSE.sub(" ", section)


def _printed(x: str, v: float) -> bool:
    return f"{v:.{len(x.split('.')[1])}f}" == x


def unsupported_numbers(section: str) -> list[str]:
    """The decimal numbers of a section's prose that none of its sources, the paper or its constants give; and every
    estimate with its interval, 'x [lo, hi]', that no single row of a source gives whole (signs included)."""
    sources, constants = directives(section)
    rows = [row for name in sources for row in source_rows(name)]
    pool = [abs(v) for row in rows for v in row] + [abs(v) for v in paper_values()] + [float(c) for c in constants]
    text = re.sub(r"\s+", " ", prose(section))
    printed = {}
    missing = []
    for x in DECIMAL.findall(text):
        if x.count(".") != 1:  # a version (rliable 1.2.0), not a measurement
            continue
        digits = len(x.split(".")[1])
        if digits not in printed:
            printed[digits] = {f"{v:.{digits}f}" for v in pool}
        if x not in printed[digits]:
            missing.append(x)
    for m in INTERVAL.finditer(text):
        if not any(all(any(_printed(x, v) for v in row) for x in m.groups()) for row in rows):
            missing.append(m[0])
    return missing


def claim_verdicts() -> dict[str, str]:
    """claims.csv's verdict of every claim (its 'whole' row, or its one part) and of every part (C6.14)."""
    by_claim, out = {}, {}
    for r in _csv("claims.csv"):
        out[f"{r['claim']}.{r['part']}"] = r["verdict"]
        by_claim.setdefault(r["claim"], {})[r["part"]] = r["verdict"]
    for claim, parts in by_claim.items():
        out[claim] = parts.get("whole", next(iter(parts.values())) if len(parts) == 1 else None)
    return out


def citation_errors(section: str, verdicts: dict[str, str]) -> list[str]:
    text = re.sub(r"\s+", " ", prose(section))  # a citation may wrap across lines
    errors = [f"{m['id']}: {m['verdict']} (claims.csv: {verdicts.get(m['id'], 'no such claim')})"
              for m in CITED.finditer(text) if verdicts.get(m["id"]) != m["verdict"]]
    strict = {m.start("id") for m in CITED.finditer(text)}
    errors += [f"{m[0]!r}: cite as '{m['id']}: {m['verdict']}'" for m in LOOSE.finditer(text)
               if m.start("id") not in strict]
    return errors


SECTIONS = hand_written_sections((ROOT / "docs" / "reproduction.md").read_text())


def test_every_artifact_has_a_discussion():
    headings = " ".join(SECTIONS)
    for artifact in ("Table I", "Fig. 8", "Table II", "Fig. 11", "tableS1", "tableS2", "Table III", "Fig. 13",
                     "Fig. 16", "tableS6"):
        assert artifact in headings, f"no discussion section names {artifact}: {sorted(SECTIONS)}"


@pytest.mark.parametrize("heading", sorted(SECTIONS))
def test_every_number_of_the_section_is_a_committed_number(heading):
    section = SECTIONS[heading]
    sources, constants = directives(section)
    assert sources, f"{heading}: no <!-- sources: ... --> comment"
    unused = [c for c in constants if c not in DECIMAL.findall(prose(section))]
    assert not unused, f"{heading}: declared constants it does not print: {unused}"
    assert unsupported_numbers(section) == [], f"{heading}: numbers none of {sources} (nor the paper) give"


@pytest.mark.parametrize("heading", sorted(SECTIONS))
def test_every_cited_verdict_is_the_ledgers(heading):
    assert citation_errors(SECTIONS[heading], claim_verdicts()) == []


def test_the_checker_catches_a_changed_number_and_a_changed_verdict():
    section = SECTIONS[next(h for h in SECTIONS if h.startswith(SECTION))]
    assert unsupported_numbers(section + "\nA made-up speed of 123.456 m/s.") == ["123.456"]
    mpc, maa2c = source_rows("table3.csv")[1], source_rows("table3.csv")[3]  # Easy speeds: every number exists,
    spliced = f"{mpc[0]:.2f} [{mpc[1]:.2f}, {maa2c[2]:.2f}]"  # but no row has this interval
    assert unsupported_numbers(section + f"\nA spliced interval {spliced}.") == [spliced]
    verdicts = claim_verdicts()
    claim, verdict = next((c, v) for c, v in verdicts.items() if v and "." not in c)
    other = next(v for v in claims_ledger.VERDICTS if v != verdict)
    assert citation_errors(f"({claim}: {other})", verdicts) != []
    assert citation_errors(f"({claim}: {verdict})", verdicts) == []
    assert citation_errors(f"{claim} {verdict}", verdicts) != []  # not in the strict form
    assert citation_errors(f"({claim}:\n  {other})", verdicts) != []  # wrapped
