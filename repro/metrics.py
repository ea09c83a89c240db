"""The metrics the suite reports, each once: its name, where its value comes from, its label and unit, which
direction is better and how many decimals the paper prints.  Tables, figures, the scorecard, the claims ledger
and the leaderboard read this table (plain data, no imports)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Metric:
    name: str
    source: str  # "test": a column of the test episodes; "timing": an entry of timing.json's decision_time
    column: str  # the test-episode column, or the timing entry
    label: str
    unit: str = ""
    better: int = 1  # +1: higher is better, -1: lower
    decimals: int = 2
    rate: bool = False  # a 0/1 column: its mean is a rate (a zero cell gets its exact upper bound)


METRICS: dict[str, Metric] = {m.name: m for m in (
    Metric("collision_rate", "test", "crashed", "collision rate", better=-1, rate=True),
    Metric("avg_speed", "test", "avg_speed", "avg. speed (m/s)", unit="m/s"),
    Metric("return", "test", "return", "test return"),
    Metric("decision_time_ms", "timing", "supervisor_ms_median", "decision time (ms)", unit="ms", better=-1,
           decimals=3),
    Metric("decision_time_per_sim_step", "timing", "ratio", "decision / sim step", better=-1),
)}
TEST_METRICS = {n: m.column for n, m in METRICS.items() if m.source == "test"}
"""Metric -> its test-episode column."""
TIMING_METRICS = {n: m.column for n, m in METRICS.items() if m.source == "timing"}
"""Metric -> the decision_time entry of timing.json it reports (median over the runs of a cell)."""
RATE_METRICS = tuple(n for n, m in METRICS.items() if m.rate)
LABELS = {n: m.label for n, m in METRICS.items()}
