"""Bounds on our own headline numbers (``data/tolerances.toml``), checked against the cache.

The file pins what the committed full runs produced, so a change of the code that moves a headline number
is caught. Each ``[[bound]]`` names one cell of a generated table, or the final point of a figure's curve::

    [[bound]]
    artifact = "table1"           # table1 | table2 | table3
    mode = "medium"
    method = "w_c=200"            # a column of the table
    metric = "collision_rate"     # collision_rate | avg_speed | decision_time_per_sim_step
    min = 0.0                     # either bound may be omitted
    max = 0.05

    [[bound]]
    artifact = "fig10"            # a curve figure: bound on the final smoothed value of a series
    mode = "hard"
    series = "bs + curriculum"
    min = 20.0
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from repro.errors import first_line
from repro.experiments import registry
from repro.experiments.specs import default_data_dir

BOUNDS_FILE = "tolerances.toml"  # in the data directory
# Band half-widths that `suggest` puts around a cached table cell: the test's sampling noise at 3 x 30
# episodes is about this size.  Decision times get only an upper bound (they depend on the machine).
HALF_WIDTH = {"collision_rate": 0.05, "avg_speed": 0.75}
# Decision times in ms depend on the machine and its load: bounded only through their ratio to a simulator step
# timed in the same pass (1.2-3.0 measured); this catches a supervisor that got ~4x slower relative to the sim.
DECISION_RATIO_MAX = 10.0


@dataclass(frozen=True)
class Bound:
    artifact: str
    mode: str
    method: str | None = None  # tables
    metric: str | None = None  # tables
    series: str | None = None  # figures
    min: float | None = None
    max: float | None = None

    @property
    def label(self) -> str:
        what = f"{self.method} {self.metric}" if self.series is None else f"{self.series} (final)"
        return f"{self.artifact} {self.mode} {what}"


@dataclass(frozen=True)
class Violation:
    bound: Bound
    value: float | None  # None: not in the cache
    reason: str

    def __str__(self) -> str:
        return f"{self.bound.label}: {self.reason}"


def default_path(data_dir: Path | str | None = None, budget: str = "full") -> Path:
    """The bounds file of a data directory (default: the budget's, see ``repro.paths``)."""
    return (Path(data_dir) if data_dir is not None else default_data_dir(budget)) / BOUNDS_FILE


def load(path: Path | str | None = None) -> list[Bound]:
    """Parse and validate the bounds file (``ValueError`` with a one-line message on a bad entry)."""
    path = Path(path) if path is not None else default_path()
    if not path.is_file():
        raise FileNotFoundError(f"no bounds file {path}: write one with `repro check --suggest TABLE --write`")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path} is not valid TOML: {first_line(e)}") from None
    known = set(Bound.__dataclass_fields__)
    bounds = []
    for i, entry in enumerate(data.get("bound", [])):
        where = f"{path}: bound #{i + 1}"
        unknown = set(entry) - known
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
        try:
            b = Bound(**entry)
        except TypeError as e:
            raise ValueError(f"{where}: {e}") from None
        art = registry.get(b.artifact)
        if b.min is None and b.max is None:
            raise ValueError(f"{where}: give min, max or both")
        if art.kind == "table" and (b.method is None or b.metric is None):
            raise ValueError(f"{where}: a table bound needs method and metric")
        if art.kind == "figure" and b.series is None:
            raise ValueError(f"{where}: a figure bound needs series")
        if (b.mode, b.method or b.series) not in {(g.mode, g.label) for g in art.groups}:
            raise ValueError(f"{where}: {art.id} has no {b.mode!r} / {b.method or b.series!r}")
        bounds.append(b)
    return bounds


def check(data_dir: Path | str | None = None, path: Path | str | None = None, budget: str = "full",
          missing_ok: bool = False, bounds: list[Bound] | None = None) -> list[Violation]:
    """Every bound (of the file ``path``, default: the data directory's; or the parsed ``bounds``) the cache
    violates: a value outside [min, max], or a missing run unless ``missing_ok``."""
    from repro.experiments.compare import curve_finals_for, method_of, table_results

    data_dir = Path(data_dir) if data_dir is not None else default_data_dir(budget)
    bounds = bounds if bounds is not None else load(path if path is not None else default_path(data_dir))
    tables = table_results(data_dir, budget) if any(b.series is None for b in bounds) else {}
    finals = curve_finals_for({b.artifact for b in bounds if b.series is not None}, data_dir, budget)
    out = []
    for b in bounds:
        if b.series is None:
            try:  # a band names the table's row label; the rows are keyed by what their runs are
                row, _ = tables.get((b.artifact, b.mode, method_of(b.artifact, b.mode, b.method), b.metric), (None, 0))
            except KeyError:  # a label the table does not declare
                row = None
            value = None if row is None or row.n_seeds == 0 or math.isnan(row.mean) else float(row.mean)
        else:
            f = finals.get((b.artifact, b.mode, b.series))
            value = None if f is None else f[0]
        if value is None:
            if not missing_ok:
                out.append(Violation(b, None, "not in the cache"))
        elif b.min is not None and value < b.min:
            out.append(Violation(b, value, f"{value:.4g} < min {b.min:g}"))
        elif b.max is not None and value > b.max:
            out.append(Violation(b, value, f"{value:.4g} > max {b.max:g}"))
    return out


def suggest(artifact_id: str, data_dir: Path | str | None = None, budget: str = "full") -> list[Bound]:
    """Bands around every complete cell (all seeds cached) of a table in the cache, per :data:`HALF_WIDTH`."""
    from repro.experiments.compare import table_results

    art = registry.get(artifact_id, "table")
    if art.kind != "table":
        raise ValueError(f"{art.id} is a figure; bands are suggested for tables")
    data_dir = Path(data_dir) if data_dir is not None else default_data_dir(budget)
    out = []
    for (tid, mode, _, metric), (row, declared) in table_results(data_dir, budget).items():
        method = row.method  # the band names the row by its label, as the table prints it
        if tid != art.id or row.n_seeds < declared or math.isnan(row.mean):
            continue
        if metric == "decision_time_ms":
            continue  # machine- and load-dependent: reported, not bounded
        if metric == "decision_time_per_sim_step":
            out.append(Bound(tid, mode, method, metric, max=DECISION_RATIO_MAX))
        else:
            hi = 1.0 if metric == "collision_rate" else math.inf
            w = HALF_WIDTH[metric]
            out.append(Bound(tid, mode, method, metric, min=round(max(0.0, row.mean - w), 4),
                             max=round(min(hi, row.mean + w), 4)))
    return out


def to_toml(bounds: list[Bound]) -> str:
    """``[[bound]]`` entries in the format :func:`load` reads."""
    blocks = []
    for b in bounds:
        lines = ["[[bound]]"]
        for k in Bound.__dataclass_fields__:
            v = getattr(b, k)
            if v is not None:
                lines.append(f"{k} = {v:.4f}" if isinstance(v, float) else f'{k} = "{v}"')
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


def rewrite(artifact_id: str, data_dir: Path | str | None = None, path: Path | str | None = None,
            budget: str = "full") -> list[Bound]:
    """Replace the bands of one table in the bounds file (default: the data directory's) by :func:`suggest`'s
    (the file's leading comment and every other artifact's bands are kept); returns the new bands."""
    path = Path(path) if path is not None else default_path(data_dir, budget)
    art = registry.get(artifact_id, "table")
    new = suggest(art.id, data_dir, budget)
    text = path.read_text() if path.is_file() else ""
    at = text.find("[[bound]]")
    header = text[:at] if at >= 0 else text
    keep = [b for b in load(path) if b.artifact != art.id] if at >= 0 else []
    from repro.runs import atomic_write_text

    atomic_write_text(path, header + to_toml(keep + new))
    return new
