"""The leaderboard as a table (paper_figures/leaderboard.{csv,md,tex} and the terminal): one row per algorithm,
its cells as the tables print them (mean [95 % CI])."""

from __future__ import annotations

import math

CELLS = (("collision rate", "collision_rate", "collision"), ("avg. speed (m/s)", "avg_speed", "speed"),
         ("test return", "return", "return"), ("IQM return", "iqm_return", "iqm"),
         ("P(better than ref.)", "p_improvement", "p_improvement"))


def _cell(row, value: str, ci: str) -> str:
    x = row[value]
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.2f} [{row[f'{ci}_ci_low']:.2f}, {row[f'{ci}_ci_high']:.2f}]"


def _rows(df):
    from repro.figures.tables import MODE_TITLES

    for _, r in df.iterrows():
        seeds = f"{int(r.n_seeds)}" + (f" x {int(r.n_episodes) // max(int(r.n_seeds), 1)}" if r.n_seeds else "")
        yield [MODE_TITLES.get(r["mode"], r["mode"]), str(r.method), seeds] + \
            [_cell(r, v, c) if r.n_seeds else "not tested yet" for _, v, c in CELLS]


def title(art, df) -> str:
    sets = sorted(set(df.test_set)) or [art.test_set]
    return (f"{art.id}: {art.title} (test set: {', '.join(sets)}; mean [95 % CI], two-level bootstrap; IQM and "
            f"P(improvement) over the runs' mean test returns, reference {art.reference})")


def markdown(art, df, missing=()) -> str:
    head = ["mode", "method", "seeds x episodes"] + [c[0] for c in CELLS]
    lines = [f"# {title(art, df)}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(cells) + " |" for cells in _rows(df)]
    if missing:
        lines += ["", f"Not cached yet: {len(missing)} runs (`repro sweep {art.id}`)."]
    return "\n".join(lines) + "\n"


def latex(art, df) -> str:
    lines = [r"\begin{tabular}{ll" + "r" * (len(CELLS) + 1) + "}", r"\hline",
             " & ".join(["mode", "method", "seeds"] + [c[0] for c in CELLS]) + r" \\", r"\hline"]
    lines += [" & ".join(c.replace("_", r"\_") for c in cells) + r" \\" for cells in _rows(df)]
    lines += [r"\hline", r"\end{tabular}"]
    return "\n".join(lines) + "\n"


def rich_table(art, df):
    from rich.table import Table

    t = Table("Mode", "Method", "Seeds x episodes", *(c[0] for c in CELLS), title=title(art, df))
    for cells in _rows(df):
        t.add_row(*cells)
    return t


def write(art, df, out, missing=()):
    from repro.figures import tables

    return tables.write(art, df, out, missing, markdown=markdown, latex=latex)
