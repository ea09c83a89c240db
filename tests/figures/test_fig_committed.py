"""Committed outputs equal what the committed cache regenerates (numbers, not image bytes).

Iterates over whatever figNN.csv / tableN.csv (and supplementary figSN / tableSN) exist in paper_figures/;
a committed output whose runs are not all in data/ fails (it cannot be regenerated), as does an empty
paper_figures/.
"""

import re
from pathlib import Path

import pandas as pd
import pytest

from repro import figures
from repro.experiments import registry

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "paper_figures"
DATA = ROOT / "data"


def committed():
    files = sorted(OUT.glob("*.csv")) if OUT.is_dir() else []
    return [f for f in files if re.fullmatch(r"(fig\d\d|table\d|figS\d|tableS\d|claims)\.csv", f.name)]


def artifact_id(f: Path) -> str:
    m = re.fullmatch(r"fig(\d\d)", f.stem)
    return f"fig{int(m.group(1))}" if m else f.stem


@pytest.mark.parametrize("path", committed() or [None], ids=lambda p: p.name if p else "none")
def test_committed_output_matches_the_cache(path, tmp_path):
    assert path is not None, f"no committed figure or table data in {OUT}"
    aid = artifact_id(path)
    status = {s.id: s.status for s in figures.figure_list("full", DATA)}[aid]
    # a sweep in progress commits what is cached (drawn with --allow-partial); nothing cached is an error
    assert status in ("complete", "analytic") or status.startswith("partial"), \
        f"committed {path.name}: its runs in data/ are {status}"
    figures.build(aid, data_dir=DATA, out=tmp_path, allow_partial=status.startswith("partial"),
                  # committed curves are of finished runs: a sweep training in this checkout does not count
                  **({"show": False} if registry.get(aid).kind == "table" else {"running": False}))
    ours, theirs = pd.read_csv(tmp_path / path.name), pd.read_csv(path)
    assert list(ours.columns) == list(theirs.columns)
    assert len(ours) == len(theirs)
    for c in ours.columns:
        if pd.api.types.is_numeric_dtype(theirs[c]):
            pd.testing.assert_series_equal(ours[c].astype(float), theirs[c].astype(float), rtol=1e-6, atol=1e-6)
        else:
            assert ours[c].astype(str).tolist() == theirs[c].astype(str).tolist(), c


def test_every_paper_figure_is_available_and_committed():
    """Fig. 1-16 of the paper: each declared, drawable from data/ (or analytic), and its outputs committed."""
    status = {s.id: s.status for s in figures.figure_list("full", DATA)}
    for n in range(1, 17):
        assert status.get(f"fig{n}") in ("complete", "analytic"), (n, status.get(f"fig{n}"))
        assert all((OUT / f"fig{n:02d}.{ext}").is_file() for ext in ("png", "pdf", "csv")), n
