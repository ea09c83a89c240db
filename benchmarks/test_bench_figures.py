"""pytest-benchmark cases of the artifact pipeline (``tox -e bench``): one figure or table regenerated from
the committed cache in a fresh interpreter (imports included), as ``repro figure N`` does from a fresh
clone. Target: < 5 s each (issue: Fig. 11-12 and Table II). Drawn with ``allow_partial`` so the case also
runs while a sweep is still filling the cache."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.mark.benchmark(group="figures")
@pytest.mark.parametrize("what", ["figure(11", "figure(12", "table(2"])
def test_regenerate_from_the_cache(benchmark, what, tmp_path):
    code = (f"from repro.figures import figure, table; {what}, data_dir={str(DATA)!r}, out={str(tmp_path)!r}, "
            "allow_partial=True)")
    if what.startswith("table"):
        code = code[:-1] + ", show=False)"

    def regenerate():
        subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)

    benchmark.extra_info.update({"artifact": what.replace("(", " "), "target_s": 5.0})
    benchmark.pedantic(regenerate, rounds=3, iterations=1, warmup_rounds=1)
