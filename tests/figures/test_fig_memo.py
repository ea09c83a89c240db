"""The drawn figures' memos (repro.figures.memo): keyed by every source file, the library versions and the input
files' bytes; a damaged memo is computed again; a replayed scene's frame read back from its memo is the computed
frame, CSV and drawing alike."""

import io
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

import repro
from repro.experiments import registry
from repro.figures import cache_dir, memo, scenes
from repro.figures.style import PNG_METADATA, paper_style


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_the_key_follows_every_source_file_and_input_file(tmp_path):
    pkg = tmp_path / "repro"
    shutil.copytree(Path(repro.__file__).parent, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    run_file = tmp_path / "test.csv"
    run_file.write_text("seed,return\n0,1.5\n")
    before = memo.key("margins", "run-a", files=[run_file], root=pkg)
    assert memo.key("margins", "run-a", files=[run_file], root=pkg) == before
    assert memo.key("margins", "run-b", files=[run_file], root=pkg) != before  # another part
    nets = pkg / "algos" / "nets.py"
    nets.write_text(nets.read_text() + "\n# a changed layer\n")
    edited = memo.key("margins", "run-a", files=[run_file], root=pkg)
    assert edited != before  # an edited source file
    run_file.write_text("seed,return\n0,1.6\n")
    assert memo.key("margins", "run-a", files=[run_file], root=pkg) != edited  # an edited input file


def test_a_miss_computes_and_a_hit_reads_back(cache):
    import numpy as np

    rows = [{"kind": "input", "value": np.int64(5), "x": np.float32(0.25), "y": float("nan")}, {"kind": "parameters"}]
    first = memo.rows("network", "k1", lambda: rows)
    assert [type(first[0][k]) for k in ("value", "x", "y")] == [int, float, float]  # NumPy scalars as plain values
    assert first[0]["value"] == 5 and first[0]["x"] == 0.25 and np.isnan(first[0]["y"])
    again = memo.rows("network", "k1", lambda: pytest.fail("a hit must not compute"))
    assert pd.DataFrame(again).equals(pd.DataFrame(first))
    assert memo.rows("network", "k2", lambda: [{"kind": "other"}]) == [{"kind": "other"}]  # another key misses


@pytest.mark.parametrize("damage", ["truncated", "a digit changed", "not json", "no digest", "another key"])
def test_a_damaged_memo_is_computed_again(cache, damage):
    rows = [{"kind": "input", "name": "observation", "value": 5}, {"kind": "parameters", "value": 12345}]
    memo.rows("network", "k1", lambda: rows)
    path = memo.path("network", "k1")
    text = path.read_text()
    data = json.loads(text)
    damaged = {"truncated": text[: len(text) // 2], "a digit changed": text.replace("12345", "12346"),
               "not json": "\x00\x01", "no digest": json.dumps({k: v for k, v in data.items() if k != "sha256"}),
               "another key": json.dumps({**data, "key": "k0"})}
    path.write_text(damaged[damage])
    assert memo.read(path, "k1") is None
    again = [{"kind": "parameters", "value": 7}]
    assert memo.rows("network", "k1", lambda: again) == again
    assert memo.read(path, "k1") == again  # rewritten


def test_an_unwritable_cache_is_only_slower(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))  # the cache directory cannot be made
    assert memo.rows("network", "k1", lambda: [{"kind": "input"}]) == [{"kind": "input"}]


def test_only_a_fresh_process_reads_memos():
    assert memo.fresh("repro.no_such_module")
    assert not memo.fresh("repro.figures.memo", "repro.no_such_module")


def _png(df, render) -> bytes:
    with paper_style() as plt:
        fig = render(df, plt)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", metadata=PNG_METADATA, bbox_inches="tight")
        plt.close(fig)
    return buf.getvalue()


@pytest.mark.parametrize("n", [1, 5, 6])
def test_a_scene_read_from_its_memo_is_the_computed_scene(cache, n):
    art = registry.get(n, "figure")
    run_dir = scenes._run_dir(art, "full", cache_dir("full"))
    compute, render, columns = scenes.replayed(art.metric)
    computed = compute(run_dir)
    miss = scenes.memoized_frame(art.metric, run_dir, compute, columns)
    hit = scenes.memoized_frame(art.metric, run_dir, lambda r: pytest.fail("a hit must not replay"), columns)

    def csv(df):
        return df.to_csv(index=False, float_format="%.6f", lineterminator="\n")

    assert csv(miss) == csv(hit) == csv(computed) and list(hit.dtypes) == list(computed.dtypes)
    assert _png(hit, render) == _png(computed, render)


@pytest.mark.slow
def test_fig6_in_fresh_processes_computes_then_reads_its_memo_and_draws_the_committed_bytes(tmp_path):
    import os
    import subprocess
    import sys

    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache")}
    code = "import sys; from repro.figures import figure; figure(6, out=sys.argv[1])"
    committed = Path(repro.__file__).resolve().parents[1] / "paper_figures"
    for k in range(2):
        subprocess.run([sys.executable, "-c", code, str(tmp_path / str(k))], env=env, check=True, capture_output=True)
        assert len(list((tmp_path / "cache" / "repro-figures").glob("margins-*.json"))) == 1  # written, then read
        for ext in ("png", "pdf", "csv"):
            assert (tmp_path / str(k) / f"fig06.{ext}").read_bytes() == (committed / f"fig06.{ext}").read_bytes(), ext
