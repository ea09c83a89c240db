"""pytest-benchmark cases of the artifact pipeline (``tox -e bench``): one figure or table regenerated from
the committed cache in a fresh interpreter (imports included), as ``repro figure N`` does from a fresh
clone. Targets: < 5 s for Fig. 11-12 and Table II; < 3 s warm for the drawn figures 2 (system), 4 (network, from
the model object: torch's import alone is 1.3-1.6 s) and 6 (safety margins, a cached episode replayed to its
decision). Drawn with ``allow_partial`` so the case also runs while a sweep is still filling the cache."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1] / "data"


TARGET_S = {"figure(2": 3.0, "figure(4": 3.0, "figure(6": 3.0}  # the others: 5 s


@pytest.mark.benchmark(group="figures")
@pytest.mark.parametrize("what", ["figure(11", "figure(12", "table(2", "figure(2", "figure(4", "figure(6"])
def test_regenerate_from_the_cache(benchmark, what, tmp_path):
    code = (f"from repro.figures import figure, table; {what}, data_dir={str(DATA)!r}, out={str(tmp_path)!r}, "
            "allow_partial=True)")
    if what.startswith("table"):
        code = code[:-1] + ", show=False)"

    def regenerate():
        subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)

    benchmark.extra_info.update({"artifact": what.replace("(", " "), "target_s": TARGET_S.get(what, 5.0)})
    benchmark.pedantic(regenerate, rounds=3, iterations=1, warmup_rounds=1)
