"""pytest-benchmark cases of the artifact pipeline (``tox -e bench``): one figure or table regenerated from
the committed cache in a fresh interpreter (imports included), as ``repro figure N`` does from a fresh
clone. Targets: < 5 s for Fig. 11-12 and Table II; < 3 s warm for the drawn figures 2 (system), 4 (network, from
the model object, its rows memoized in the user cache: repro.figures.schematics) and 6 (safety margins, a cached
episode replayed to its decision), as the command ``repro figure N`` (start-up and exit included) and as the
library call.  Drawn with ``allow_partial`` so the case also runs while a sweep is still filling the cache.
"Warm": one round first fills the caches (compiled kernels, the network memo, action logs)."""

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


@pytest.mark.benchmark(group="cli")
@pytest.mark.parametrize("argv", [["figure", "2"], ["figure", "4"], ["figure", "6"], ["--help"]],
                         ids=lambda a: " ".join(a))
def test_cli_warm(benchmark, argv, tmp_path):
    """``repro figure 2 / 4 / 6`` (target < 3 s each, warm) and ``repro --help`` (the start-up every command
    pays), as a user runs them: a fresh ``python -m repro.cli``."""
    out = ["--out", str(tmp_path), "--data-dir", str(DATA)] if argv[0] == "figure" else []

    def run():
        subprocess.run([sys.executable, "-m", "repro.cli", *argv, *out], check=True, capture_output=True)

    benchmark.extra_info.update({"command": "repro " + " ".join(argv), "target_s": 3.0 if out else None})
    benchmark.pedantic(run, rounds=5, iterations=1, warmup_rounds=1)
