"""Hostile inputs: bad option values, damaged run files of every kind under every command that reads them, and
unwritable output paths.  Each answers one line ``error: ...`` naming the option or the file, exit 2 (``repro
cache verify``: a table of the damaged files, exit 1); never a traceback, never a silently wrong result.

The damaged runs are copies in a temporary cache (``--data-dir``); the intact ones are links to data/runs,
which is only read."""

import errno
import gzip
import os
import shutil
from pathlib import Path

import pytest

from repro import runs
from repro.cli import main
from repro.experiments import registry

DATA = Path(__file__).resolve().parents[1] / "data"
FIG9 = registry.get("fig9").specs()[0].run_id  # reads evals.csv (fig10 of the same runs: train.csv.gz)
TABLE1 = registry.get("table1").specs()[0].run_id  # reads test.csv
DRAWN = registry.get("fig2").specs()[0].run_id  # Fig. 2 labels from its manifest; Fig. 6 replays its test episode
SMALL = DATA / "runs" / "ma2c-medium-local-wc200-s2000-42d62c9d"  # a Table I run, for eval and rollout
UNWRITABLE = Path("/sys/kernel")  # a directory even root cannot write into (sysfs)


def _writable(d: Path) -> bool:
    import tempfile

    try:
        fd, name = tempfile.mkstemp(dir=d)
    except OSError:
        return False
    os.close(fd)
    os.unlink(name)
    return True


needs_unwritable = pytest.mark.skipif(not UNWRITABLE.is_dir() or _writable(UNWRITABLE),
                                      reason=f"{UNWRITABLE} is writable here")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(code, err, *needles, exit_code=2):
    lines = err.strip().splitlines()
    assert code == exit_code and len(lines) == 1 and lines[0].startswith("error: "), (code, err)
    assert all(n in lines[0] for n in needles), (needles, lines[0])
    return lines[0]


class TmpCache(type(Path())):
    """The temporary cache's path, with its ``damage`` function."""

    damage = None


@pytest.fixture
def cache(tmp_path):
    """A run cache of links to the runs of fig9 / fig10 / table1 and tolerances.toml; ``cache.damage(run, file,
    how)`` replaces one run by a copy whose file is damaged and returns the file's path."""
    data = tmp_path / "data"
    (data / "runs").mkdir(parents=True)
    ids = {s.run_id for a in ("fig9", "table1") for s in registry.get(a).specs()} | {SMALL.name, DRAWN}
    for rid in ids:
        os.symlink(DATA / "runs" / rid, data / "runs" / rid)
    shutil.copy(DATA / "tolerances.toml", data / "tolerances.toml")

    def damage(rid: str, name: str, how: str) -> Path:
        d = data / "runs" / rid
        if d.is_symlink():
            d.unlink()
            shutil.copytree(DATA / "runs" / rid, d)
        f = d / name
        f.write_bytes(DAMAGE[how](f.read_bytes(), name.endswith(".gz")))
        return f

    data = TmpCache(data)
    data.damage = damage
    return data


def _text_op(op):
    def apply(raw: bytes, gz: bool) -> bytes:
        text = op((gzip.decompress(raw) if gz else raw).decode())
        return gzip.compress(text.encode(), mtime=0) if gz else text.encode()
    return apply


def _half_rows(text: str) -> str:
    lines = text.splitlines(keepends=True)
    return "".join(lines[: 1 + (len(lines) - 1) // 2])


def _drop_first_column(text: str) -> str:
    return "".join(line.split(",", 1)[1] for line in text.splitlines(keepends=True))


def _not_a_number(text: str) -> str:
    lines = text.splitlines(keepends=True)
    cells = lines[2].split(",")
    cells[2] = "abc"
    lines[2] = ",".join(cells)
    return "".join(lines)


DAMAGE = {
    "half_rows": _text_op(_half_rows),  # the file lost its second half, cleanly at a row
    "half_bytes": lambda raw, gz: raw[: len(raw) // 2],  # truncated mid-byte-stream (a gzip without its end)
    "no_column": _text_op(_drop_first_column),
    "not_a_number": _text_op(_not_a_number),
    "garbage": lambda raw, gz: b"\x00\xffgarbage,\"unterminated\n" + bytes(range(256)) * 3,
    "empty": lambda raw, gz: b"",
}


# --- damaged run files under the commands that read them ------------------------------------------------
READERS = [  # (command, run, file, damage, what the line says)
    (["figure", "9"], FIG9, "evals.csv", "half_rows", "rows, its run declares"),
    (["figure", "9"], FIG9, "evals.csv", "half_bytes", ""),
    (["figure", "9"], FIG9, "evals.csv", "no_column", "no column train_episode"),
    (["figure", "9"], FIG9, "evals.csv", "not_a_number", "is not a number"),
    (["figure", "9"], FIG9, "evals.csv", "garbage", ""),
    (["figure", "9"], FIG9, "evals.csv", "empty", "not a CSV table"),
    (["figure", "9"], FIG9, "manifest.json", "garbage", "not valid JSON"),
    (["figure", "10"], FIG9, "train.csv.gz", "half_bytes", "truncated or not gzip"),
    (["figure", "10"], FIG9, "train.csv.gz", "garbage", "truncated or not gzip"),
    (["figure", "10"], FIG9, "train.csv.gz", "half_rows", "rows, its run declares 20000"),
    (["figure", "10"], FIG9, "train.csv.gz", "no_column", "no column episode"),
    (["figure", "10"], FIG9, "train.csv.gz", "not_a_number", "is not a number"),
    (["table", "1"], TABLE1, "test.csv", "half_rows", "rows, its run declares 30"),
    (["table", "1"], TABLE1, "test.csv", "half_bytes", ""),
    (["table", "1"], TABLE1, "test.csv", "no_column", "no column seed"),
    (["table", "1"], TABLE1, "test.csv", "not_a_number", "is not a number"),
    (["table", "1"], TABLE1, "test.csv", "garbage", ""),
    (["table", "1"], TABLE1, "test.csv", "empty", "not a CSV table"),
    (["table", "1"], TABLE1, "manifest.json", "garbage", "not valid JSON"),
    (["table", "1"], TABLE1, "test.json", "garbage", "not valid JSON"),
    (["figure", "2"], DRAWN, "manifest.json", "garbage", "not valid JSON"),
    (["figure", "6"], DRAWN, "test.csv", "half_rows", "rows, its run declares 30"),
    (["figure", "6"], DRAWN, "test.csv", "no_column", "no column seed"),
    (["compare"], TABLE1, "test.csv", "half_rows", "rows, its run declares 30"),
    (["compare"], TABLE1, "test.csv", "no_column", "no column seed"),
    (["compare"], TABLE1, "test.csv", "garbage", ""),
    (["check"], TABLE1, "test.csv", "half_rows", "rows, its run declares 30"),
    (["check"], TABLE1, "test.csv", "no_column", "no column seed"),
    (["check"], TABLE1, "test.csv", "garbage", ""),
    (["eval"], SMALL.name, "test.csv", "half_rows", "re-test the run: repro eval --force"),
    (["eval"], SMALL.name, "model.pt", "half_bytes", "truncated, or not a PyTorch weights file"),
    (["eval"], SMALL.name, "manifest.json", "half_bytes", "not valid JSON"),
    (["rollout", "--backend", "fast", "--policy"], SMALL.name, "model.pt", "half_bytes", "truncated, or not a PyTorch"),
    (["rollout", "--backend", "fast", "--policy"], SMALL.name, "manifest.json", "garbage", "not valid JSON"),
]


@pytest.mark.parametrize(("argv", "rid", "name", "how", "needle"), READERS,
                         ids=[f"{' '.join(c[0][:2])}-{c[2]}-{c[3]}" for c in READERS])
def test_a_damaged_run_file_is_one_line_naming_it(capsys, cache, tmp_path, argv, rid, name, how, needle):
    path = cache.damage(rid, name, how)
    if argv[0] in ("eval", "rollout"):
        argv = [*argv, cache / "runs" / rid] + (["--out", tmp_path / "r.csv"] if argv[0] == "rollout" else [])
    else:
        argv = [*argv, "--data-dir", cache] + ({"compare": ["--out", tmp_path / "r.md"]}.get(argv[0]) or
                                                ([] if argv[0] == "check" else ["--out", tmp_path]))
    line = one_line(*run(capsys, *argv)[::2], str(path), needle)
    assert "missing" not in line and "repro sweep" not in line  # damaged, not "missing, sweep it"


def test_cache_verify_lists_every_damaged_file_and_exits_1(capsys, cache):
    other = registry.get("table1").specs()[2].run_id
    damaged = [cache.damage(FIG9, "evals.csv", "half_rows"), cache.damage(FIG9, "train.csv.gz", "half_bytes"),
               cache.damage(FIG9, "model.pt", "half_bytes"), cache.damage(TABLE1, "test.json", "garbage"),
               cache.damage(other, "test.csv", "half_rows"), cache.damage(SMALL.name, "manifest.json", "garbage")]
    code, out, err = run(capsys, "cache", "verify", "--data-dir", cache)
    n = len(list((cache / "runs").iterdir()))
    assert code == 1 and f"4 of {n} runs damaged" in out, (code, out, err)
    rows = [line for line in out.splitlines() if line.startswith("│ ") and line.split("│")[2].strip()]
    assert sorted(line.split("│")[2].strip() for line in rows) == sorted(f.name for f in damaged), out
    code, out, _ = run(capsys, "cache", "verify", "--data-dir", cache, registry.get("table1").specs()[1].run_id)
    assert code == 0 and "1 runs verified: no damaged file" in out


def test_cache_verify_checks_the_model_hash_the_manifest_records(capsys, cache):
    import json

    d = cache.damage(SMALL.name, "timing.json", "half_rows").parent  # a copy to edit
    manifest = json.loads((d / "manifest.json").read_text())
    manifest["model_sha256"] = "0" * 64
    (d / "manifest.json").write_text(json.dumps(manifest))
    code, out, _ = run(capsys, "cache", "verify", "--data-dir", cache, d.name)
    assert code == 1 and "model.pt" in out and "SHA-256" in out
    manifest["model_sha256"] = runs.model_sha256(d / "model.pt")
    (d / "manifest.json").write_text(json.dumps(manifest))
    assert run(capsys, "cache", "verify", "--data-dir", cache, d.name)[0] == 0


def test_cache_verify_of_an_unknown_run_is_one_line(capsys, cache):
    one_line(*run(capsys, "cache", "verify", "--data-dir", cache, "no-such-run")[::2], "no-such-run")


@pytest.mark.parametrize("name", list(runs.RUN_FILES))
def test_every_run_file_kind_is_checked_by_its_contract(tmp_path, name):
    """Each entry of the contract table: a damaged copy raises DamagedFileError naming the file (the table is
    what every reader goes through, so a kind of file added to it is checked everywhere)."""
    from repro.errors import DamagedFileError

    src = next((d for d in sorted((DATA / "runs").iterdir()) if (d / name).is_file()), None)
    assert src is not None, f"no cached run has {name}"
    d = tmp_path / src.name
    shutil.copytree(src, d)
    manifest = runs.read_manifest(d)
    assert len(runs.read_run_csv(d, name, manifest)) > 0
    for how in ("no_column", "not_a_number", "garbage", "empty"):
        (d / name).write_bytes(DAMAGE[how]((src / name).read_bytes(), name.endswith(".gz")))
        with pytest.raises(DamagedFileError, match=name.replace(".", r"\.")):
            runs.read_run_csv(d, name, manifest)


# --- bad values ------------------------------------------------------------------------------------------
BAD_VALUES = [
    (["train", "--tn", "0", "--episodes", "1"], "tn (supervisor horizon) must be 1 to 14"),
    (["train", "--tn", "15", "--episodes", "1"], "tn (supervisor horizon) must be 1 to 14"),
    (["train", "--tn", "100000", "--episodes", "1"], "must be 1 to 14 policy steps, got 100000"),
    (["train", "--tn", "1e20", "--episodes", "1"], "Invalid value for '--tn'"),
    (["train", "--tn", "2.5", "--episodes", "1"], "Invalid value for '--tn'"),
    (["eval", SMALL, "--tn", "0"], "Invalid value for '--tn': takes an integer 1 to 14"),
    (["eval", SMALL, "--tn", "100000"], "Invalid value for '--tn': takes an integer 1 to 14"),
    (["eval", SMALL, "--tn", "1e20"], "Invalid value for '--tn'"),
    (["eval", SMALL, "--tn", "-1"], "Invalid value for '--tn'"),
    (["rollout", "--tn", "15"], "Invalid value for '--tn': takes an integer 1 to 14"),
    (["rollout", "--tn", "eight"], "Invalid value for '--tn'"),
    (["bench", "supervisor", "--tns", "3,99"], "Invalid value for '--tns'"),
    (["bench", "supervisor", "--tns", "none"], "Invalid value for '--tns'"),  # the bench times a supervisor
    (["bench", "train", "--tns", "none,1e9"], "Invalid value for '--tns'"),
    (["rollout", "--video", "ep.avi"], "--video must name a .gif or .mp4"),
    (["cache", "verify", "--data-dir", "no/such/data"], "no data directory no/such/data"),
]


@pytest.mark.parametrize(("argv", "needle"), BAD_VALUES, ids=[" ".join(map(str, a)) for a, _ in BAD_VALUES])
def test_a_bad_value_is_one_line_at_parse_time(capsys, argv, needle):
    one_line(*run(capsys, *argv)[::2], needle)


# --- unwritable outputs ----------------------------------------------------------------------------------
UNWRITABLE_OUTPUTS = [
    (["figure", "3", "--out", UNWRITABLE], UNWRITABLE / "fig03"),
    (["figure", "3", "--out", UNWRITABLE / "new"], UNWRITABLE / "new"),
    (["table", "1", "--out", UNWRITABLE], UNWRITABLE / "table1.csv"),
    (["compare", "--out", UNWRITABLE / "scorecard.md"], UNWRITABLE / "scorecard.md"),
    (["rollout", "--backend", "fast", "--out", UNWRITABLE / "ep.csv"], UNWRITABLE / "ep.csv"),
    (["train", "--episodes", "1", "--run-dir", UNWRITABLE / "run"], UNWRITABLE / "run"),
    (["check", "--suggest", "table1", "--write", "--bounds", UNWRITABLE / "t.toml"], UNWRITABLE / "t.toml"),
]


@needs_unwritable
@pytest.mark.parametrize(("argv", "path"), UNWRITABLE_OUTPUTS, ids=[a[0] + "-" + a[-1].name for a, _ in
                                                                     UNWRITABLE_OUTPUTS])
def test_an_unwritable_output_is_one_line_naming_it(capsys, argv, path):
    one_line(*run(capsys, *argv)[::2], str(path))


@needs_unwritable
def test_an_unwritable_video_is_one_line_naming_it(capsys):
    one_line(*run(capsys, "rollout", "--backend", "fast", "--mode", "easy", "--video", UNWRITABLE / "ep.gif")[::2],
             f"cannot write {UNWRITABLE / 'ep.gif'}")


def test_a_sweep_of_a_complete_cache_writes_nothing(capsys, cache, monkeypatch):
    """`repro sweep` on a complete cache whose INDEX.csv is up to date and read-only: nothing to write, exit 0;
    an out-of-date INDEX.csv that cannot be written is one line naming it."""
    from repro.errors import UnwritableError
    from repro.experiments.cache import write_index

    write_index(cache)

    def read_only(path, data):
        raise UnwritableError(path, OSError(errno.EROFS, "Read-only file system"))

    monkeypatch.setattr(runs, "atomic_write_bytes", read_only)
    code, _, err = run(capsys, "sweep", "table1", "--data-dir", cache)
    assert code == 0, err
    (cache / "INDEX.csv").write_text("stale\n")
    code, _, err = run(capsys, "sweep", "table1", "--data-dir", cache)  # the plan's table, then the error
    assert code == 2 and err.strip().splitlines()[-1].startswith(f"error: cannot write {cache / 'INDEX.csv'}: "
                                                                 "Read-only file system"), err


def test_eval_of_a_run_in_training_says_so(capsys, tmp_path):
    import json

    d = tmp_path / SMALL.name
    shutil.copytree(SMALL, d)
    manifest = json.loads((d / "manifest.json").read_text())
    manifest.update(status="running", episodes_done=400)
    (d / "manifest.json").write_text(json.dumps(manifest))
    (d / ".lock").write_text(f"{os.getpid()}\n")  # this process holds it, as a trainer would
    line = one_line(*run(capsys, "eval", d)[::2], f"{d} is being trained by process {os.getpid()}")
    assert "repro train" not in line
    (d / ".lock").unlink()
    one_line(*run(capsys, "eval", d)[::2], "training unfinished", "the same repro train command resumes it")
