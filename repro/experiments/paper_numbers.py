"""Every number the paper reports in §V (reference-code.md §11), as data.

Table cells are keyed like the rows of the generated tables: (table, mode, method, metric); the paper's claims
are the ledger of ``repro.experiments.claims``.
"""

from __future__ import annotations

from repro.experiments.registry import T_N, W_C

_T1_COLLISION = (0.1, 0.0, 0.0, 0.0, 0.0)
_T1_SPEED = (24.77, 24.09, 24.08, 23.69, 23.62)

_T2_METHODS = ("bs",) + tuple(f"bs + T_n={t}" for t in T_N)
_T2 = {
    ("easy", "collision_rate"): (0, 0, 0, 0, 0, 0, 0, 0, 0),
    ("easy", "avg_speed"): (23.53, 25.12, 25.38, 25.27, 27.72, 27.50, 25.89, 25.82, 25.74),
    ("easy", "decision_time_ms"): (None, 4.90, 7.62, 8.30, 8.93, 10.07, 11.08, 12.62, 14.71),
    ("medium", "collision_rate"): (0.07, 0.03, 0.01, 0, 0, 0, 0, 0, 0.01),
    ("medium", "avg_speed"): (20.30, 24.22, 24.61, 24.13, 24.08, 24.19, 23.74, 24.35, 24.13),
    ("medium", "decision_time_ms"): (None, 14.75, 14.64, 16.78, 17.55, 19.40, 21.29, 23.22, 26.89),
    ("hard", "collision_rate"): (0.16, 0.14, 0.03, 0, 0, 0, 0.03, 0.05, 0.05),
    ("hard", "avg_speed"): (21.71, 22.52, 22.56, 22.58, 22.73, 23.01, 22.52, 21.31, 21.83),
    ("hard", "decision_time_ms"): (None, 14.75, 23.13, 25.69, 28.13, 31.45, 35.93, 39.43, 50.13),
}

_T3_METHODS = ("MPC", "MAA2C", "MAACKTR", "MAPPO", "bs + T_n=8")
_T3 = {
    ("easy", "collision_rate"): (0.03, 0.02, 0.08, 0, 0),
    ("easy", "avg_speed"): (22.05, 21.00, 24.71, 25.70, 25.72),
    ("medium", "collision_rate"): (0.03, 0.08, 0.12, 0.02, 0),
    ("medium", "avg_speed"): (19.67, 19.33, 21.94, 24.00, 24.08),
    ("hard", "collision_rate"): (0.40, 0.52, 0.18, 0.34, 0),
    ("hard", "avg_speed"): (21.02, 19.68, 18.19, 22.41, 22.73),
}


def _cells() -> dict[tuple[str, str, str, str], float]:
    out = {}
    for w, c, v in zip(W_C, _T1_COLLISION, _T1_SPEED, strict=True):
        out[("table1", "medium", f"w_c={w:g}", "collision_rate")] = c
        out[("table1", "medium", f"w_c={w:g}", "avg_speed")] = v
    for table, methods, rows in (("table2", _T2_METHODS, _T2), ("table3", _T3_METHODS, _T3)):
        for (mode, metric), vals in rows.items():
            for m, v in zip(methods, vals, strict=True):
                if v is not None:
                    out[(table, mode, m, metric)] = float(v)
    return out


TABLE_CELLS = _cells()

# The decimals the paper prints where they differ from its tables' two (a printed 0 counts as 0.00): half the last
# printed digit is the rounding allowance of a cell's verdict (DECISIONS.md §7)
PRINTED_DECIMALS = {("table1", "medium", "w_c=10", "collision_rate"): 1}

# Paper-internal inconsistencies worth showing next to the numbers (reference-code.md §10, 28-30).
NOTES = {
    ("table3", "easy", "bs + T_n=8", "avg_speed"): "Table II gives 27.72 for the same cell",
    ("table2", "easy", "bs + T_n=8", "avg_speed"): "Table III gives 25.72 for the same cell",
    ("table2", "easy", "bs", "avg_speed"): "the text says 23.52",
    ("table2", "medium", "bs + T_n=3", "decision_time_ms"): "identical to Hard T_n=3 (likely copied)",
    ("table2", "hard", "bs + T_n=3", "decision_time_ms"): "identical to Medium T_n=3 (likely copied)",
}
