"""The numbers docs/reproduction.md's Table III discussion quotes are the committed artifacts' numbers.

The discussion is written by hand; its three tables (Table III, the probabilities of improvement, the end of
Fig. 13) are re-read here from paper_figures/table3.csv, tableS4.csv and fig13.csv, rounded as printed, so a
regenerated artifact with a stale discussion fails instead of leaving the verdict quoting old runs."""

import csv
import re
from pathlib import Path

import pytest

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
