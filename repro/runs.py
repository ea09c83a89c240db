"""The run contract: one run directory, its files, its manifest, its status, its name, and how it is read.

Everything that writes or reads a run directory goes through this module: training and testing
(``repro.algos``), the sweep, the cache and ``INDEX.csv`` (``repro.experiments``), the figures and the CLI.
It imports neither torch nor numpy at module level (the readers and the CLI start without them).  The file
names are fixed (committed runs use them):

- ``manifest.json``  who/what/where: run id, config, config hash, training status (:class:`RunStatus`:
  "running" until training finishes, then "complete"),
  versions, git sha, machine, episodes done, wall time, steps/s, created/finished timestamps, and
  ``segments``: one entry per training start or resume (the episode it started from, its git sha, whether
  the package source differed from that commit, package versions), so a run trained partly by later code
  says so;
- ``train.csv.gz``   one row per training episode (:data:`TRAIN_COLUMNS`; floats to 8 significant digits,
  which keeps a 20,000-episode log near 0.5 MB; the checkpoint keeps them exact); written when training
  finishes (a running run's rows so far are in checkpoint.pt);
- ``evals.csv``      one row per evaluation episode during training (:data:`EVAL_COLUMNS`; rewritten at every
  checkpoint, so a running run shows its learning curve);
- ``model.pt``       the final weights (a ``state_dict``; none for an evaluation-only run, whose manifest has
  ``"eval_only": true``);
- ``checkpoint.pt``  model, optimiser, generator state, episodes done and the rows so far (for resuming);
- ``test.csv`` / ``test.json``  the final test (:data:`TEST_COLUMNS`; written by ``repro.algos.evaluate``);
- ``test_power.csv``  the high-power test set (DECISIONS.md §2: 500 more episodes with seeds disjoint from the
  paper's 30; :data:`TEST_COLUMNS`), for the runs a claim or table uses; ``test_power.partial.csv`` holds its
  finished chunks while it runs;
- ``policy_episode.csv``  one recorded test episode (only the runs a policy figure draws, Fig. 15);
- ``timing.json``    wall-clock measurements only (:data:`WALL_CLOCK_METRICS` of the training, evaluation and
  test episodes, the decision-time pass of ``repro.experiments.decision_time``). Every other file is a
  deterministic function of the config: the same run repeated on the same machine gives the same bytes.
- ``test_actions/<index>.csv``  the policy's proposals of a final-test episode replayed for a scene figure
  (``repro.experiments.replay``): replays read them instead of running the policy (no torch), and check the
  return against test.csv either way.

While a process trains in a run directory it holds an exclusive lock on its ``.lock`` file (removed when
training stops); a second process training the same run stops with an error instead of interleaving.

A run is identified by ``run_id(cfg) = f"{run_name(cfg)}-{config_hash(cfg)}"``: a readable name plus
8 hex digits of the SHA-256 of the canonical JSON of every config field, where ``init_from`` (the
curriculum parent's directory) is replaced by the parent's run id (its directory name), so the hash
does not depend on where the data lives.  Every file is written atomically (temp file + fsync +
``os.replace``: :func:`atomic_write_bytes`), so a reader or a crash never sees half a file.

A run's status (:func:`run_status`, :attr:`RunRecord.status`) is one of :class:`RunStatus`, from its files
alone: new (no manifest), running (training started and not finished: in progress, or interrupted, and
training again resumes it), trained (manifest "complete" and model.pt written, or an evaluation-only run),
complete (trained and tested: test.json written).
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import gzip
import hashlib
import io
import json
import os
import platform
import subprocess
import tempfile
import zlib
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from repro.errors import DamagedFileError, ReproUsageError, UnwritableError, first_line

MANIFEST = "manifest.json"
TRAIN_CSV = "train.csv.gz"
EVALS_CSV = "evals.csv"
MODEL = "model.pt"
CHECKPOINT = "checkpoint.pt"
TEST_CSV = "test.csv"
TEST_JSON = "test.json"
POWER_CSV = "test_power.csv"  # the high-power test set (DECISIONS.md §2), written when complete
POWER_PARTIAL_CSV = "test_power.partial.csv"  # its finished chunks while it runs (resumable)
# its episodes (repro.protocol.POWER_SEEDS): 500, the first 200 for an evaluation-only run (the MPC)
POWER_EPISODES, POWER_EPISODES_EVAL_ONLY = 500, 200
LOCK = ".lock"
POLICY_EPISODE = "policy_episode.csv"
TIMING = "timing.json"

EPISODE_METRICS = ("return", "avg_speed", "crashed", "steps", "merged", "interventions", "supervisor_ms")
# Per-episode metrics that are wall-clock times: never written to the deterministic files (the CSVs below,
# test.json); their means go to timing.json.
WALL_CLOCK_METRICS = ("supervisor_ms",)
TRAIN_FLOAT_FORMAT = "%.8g"
TRAIN_COLUMNS = ("episode", "n_cav", "steps", "return", "avg_speed", "crashed", "merged", "interventions",
                 "loss", "entropy")
EVAL_COLUMNS = ("train_episode", "eval_index", "seed", "n_cav", "return", "avg_speed", "crashed", "steps",
                "merged", "interventions")
TEST_COLUMNS = ("seed", "n_cav", "return", "avg_speed", "crashed", "steps", "merged", "interventions")
POLICY_EPISODE_COLUMNS = ("step", "vehicle", "is_cav", "x", "y", "speed", "lane", "crashed", "action")



# --- status -----------------------------------------------------------------------------------------
class RunStatus(StrEnum):
    """Where a run stands (the module docstring says how each is read from the files).  The manifest's
    ``status`` field holds RUNNING or COMPLETE: the training's own state."""

    NEW = "new"
    RUNNING = "running"
    TRAINED = "trained"
    COMPLETE = "complete"


def status_of(manifest: dict | None, run_dir) -> RunStatus:
    """The status of ``run_dir`` given its manifest (None: there is none); an evaluation-only run (the MPC,
    ``"eval_only": true``) has no model.pt."""
    if manifest is None:
        return RunStatus.NEW
    run_dir = Path(run_dir)
    if manifest.get("status") != RunStatus.COMPLETE or not (manifest.get("eval_only") is True
                                                            or (run_dir / MODEL).is_file()):
        return RunStatus.RUNNING
    return RunStatus.COMPLETE if (run_dir / TEST_JSON).is_file() else RunStatus.TRAINED


def run_status(run_dir) -> RunStatus:
    """The status of ``run_dir`` (``DamagedFileError`` when its manifest is unreadable)."""
    return status_of(read_manifest(run_dir), run_dir)


def is_trained(run_dir) -> bool:
    """Training finished (trained or complete)."""
    return run_status(run_dir) in (RunStatus.TRAINED, RunStatus.COMPLETE)


def is_complete(run_dir) -> bool:
    """Trained and tested."""
    return run_status(run_dir) is RunStatus.COMPLETE


# --- identity ---------------------------------------------------------------------------------------
# Fields added after the first cached runs, with the value every run made before they existed implicitly had:
# a field is hashed only when it differs from that value, so those runs keep their ids.  This is a frozen
# hashing rule, independent of the fields' current defaults: the benchmarks' runs made before the variants
# existed are "coded", and a coded MAPPO config leaves every standard-only field None.  A field added to a
# config later joins this list, or every cached run of that config changes its id.
LATER_FIELDS = {"stored_action": "executed", "lanes": 1, "w_l": None, "variant": "coded", "supervisor_mode": "paper",
                **dict.fromkeys(("gae_lambda", "epochs", "batch_episodes", "value_clip", "entropy_coef",
                                 "value_coef", "adam_eps", "huber_delta"))}


def semantic_config(cfg) -> dict:
    """Every config field, with ``init_from`` reduced to the parent's run id (its directory name)."""
    d = dataclasses.asdict(cfg)
    for key, default in LATER_FIELDS.items():
        if key in d and d[key] == default:
            del d[key]
    if d.get("tn", 0) is None:  # without a supervisor the proposed action is the executed one, and no mode acts
        d.pop("stored_action", None)
        d.pop("supervisor_mode", None)
    if d.get("init_from") is not None:
        d["init_from"] = Path(str(d["init_from"])).name
    return d


def config_hash(cfg) -> str:
    """8 hex chars of the SHA-256 of the canonical JSON of :func:`semantic_config`."""
    text = json.dumps(semantic_config(cfg), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def run_name(cfg) -> str:
    """Readable name, e.g. ``ma2c-hard-local-wc200-tn8-s0`` (``-cur`` appended for curriculum runs,
    ``-legacy`` after the horizon for the authors' supervisor, ``-lanes2`` for the multiple through-lane
    scenario, ``-standard`` for a benchmark's standard variant)."""
    parts = [cfg.algo, cfg.mode, cfg.reward, f"wc{cfg.w_c:g}"]
    if cfg.tn is not None:
        parts.append(f"tn{cfg.tn}")
        if getattr(cfg, "supervisor_mode", "paper") != "paper":  # the authors' supervisor (docs/supervisor.md)
            parts.append(cfg.supervisor_mode)
    if getattr(cfg, "lanes", 1) != 1:
        parts.append(f"lanes{cfg.lanes}")
    if getattr(cfg, "w_l", None) is not None:
        parts.append(f"wl{cfg.w_l:g}")
    if cfg.tn is not None and getattr(cfg, "stored_action", "executed") != "executed":
        parts.append(f"store-{cfg.stored_action}")
    if getattr(cfg, "variant", "coded") != "coded":  # the benchmarks' standard variant (DECISIONS.md §5)
        parts.append(cfg.variant)
    parts.append(f"s{cfg.seed}")
    if cfg.init_from is not None:
        parts.append("cur")
    return "-".join(parts)


def run_id(cfg) -> str:
    return f"{run_name(cfg)}-{config_hash(cfg)}"


# --- atomic writes ------------------------------------------------------------------------------------
def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to a temp file beside ``path``, fsync it, then ``os.replace`` it into place: the one
    writer of run files and ``INDEX.csv`` (after a crash ``path`` holds the old bytes or the new, never a part,
    and no temp file is left)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as e:  # read-only, no permission, no space: name the file asked for, not the temp file
        raise UnwritableError(path, e) from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; run files are meant to be shared
        os.replace(tmp, path)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError):
            raise UnwritableError(path, e) from None
        raise
    return path


def write_if_changed(path, text: str) -> Path:
    """:func:`atomic_write_text` unless ``path`` holds ``text`` already (a read-only file that is up to date
    needs no write)."""
    try:
        if Path(path).read_text() == text:
            return Path(path)
    except (OSError, UnicodeDecodeError):
        pass
    return atomic_write_text(path, text)


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def atomic_write_json(path, obj) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def csv_text(columns: dict, order, float_format: str | None = None) -> str:
    """CSV of a column dict (lists of equal length) in the column ``order``; floats round-trip exactly
    unless a ``float_format`` (e.g. "%.8g") is given."""
    import pandas as pd

    frame = pd.DataFrame({c: list(columns[c]) for c in order}, columns=list(order))
    return frame.to_csv(index=False, float_format=float_format)


def atomic_write_csv(path, columns: dict, order, float_format: str | None = None) -> Path:
    """Write columns as CSV (gzip with a fixed header when ``path`` ends in .gz: reproducible bytes)."""
    data = csv_text(columns, order, float_format).encode()
    if str(path).endswith(".gz"):
        data = gzip.compress(data, compresslevel=6, mtime=0)
    return atomic_write_bytes(path, data)


def read_csv_text(path) -> str:
    """A run's CSV file as text, as :func:`atomic_write_csv` wrote it (gunzipped when ``path`` ends in .gz)."""
    return csv_bytes_text(path, Path(path).read_bytes())


def csv_bytes_text(path, raw: bytes) -> str:
    """The text of the CSV file ``path`` whose bytes are ``raw``."""
    return (gzip.decompress(raw) if str(path).endswith(".gz") else raw).decode()


def atomic_torch_save(path, obj) -> Path:
    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    return atomic_write_bytes(path, buf.getvalue())


def read_timing(run_dir) -> dict:
    """The run's timing.json ({} when there is none or it is unreadable: timings are never essential)."""
    try:
        return json.loads((Path(run_dir) / TIMING).read_text())
    except (OSError, ValueError):
        return {}


def update_timing(run_dir, **sections) -> Path:
    """Set top-level sections of the run's timing.json (e.g. ``test={...}``), keeping the others."""
    timing = read_timing(run_dir)
    timing.update(sections)
    return atomic_write_json(Path(run_dir) / TIMING, timing)


def wall_clock_means(rows: list[dict]) -> dict:
    """``{"<metric>_mean": ...}`` of the wall-clock metrics of episode rows (what timing.json records)."""
    clock = WallClock()
    for r in rows:
        clock.add(r)
    return clock.means()


class WallClock:
    """Running sums of the wall-clock metrics of episodes (kept apart from the deterministic rows)."""

    def __init__(self, sums: dict | None = None, count: int = 0):
        self.sums = dict(sums) if sums else dict.fromkeys(WALL_CLOCK_METRICS, 0.0)
        self.count = int(count)

    def add(self, row: dict) -> None:
        for k in WALL_CLOCK_METRICS:
            self.sums[k] += float(row[k])
        self.count += 1

    def means(self) -> dict:
        return {f"{k}_mean": (v / self.count if self.count else None) for k, v in self.sums.items()}

    def state(self) -> dict:
        return {"sums": self.sums, "count": self.count}

    @classmethod
    def restore(cls, states: dict | None, **rows) -> dict:
        """The clocks of a checkpoint: its ``wall_clock`` entry, or for a checkpoint written before it existed
        the wall-clock columns its rows held (taken out of them, so the rows are the current columns)."""
        out = {}
        for name, columns in rows.items():
            legacy = {k: columns.pop(k) for k in WALL_CLOCK_METRICS if k in columns}
            if states and name in states:
                out[name] = cls(states[name]["sums"], states[name]["count"])
            else:
                n = len(next(iter(legacy.values()), []))
                out[name] = cls({k: float(sum(legacy.get(k, []))) for k in WALL_CLOCK_METRICS}, n)
        return out


# --- provenance ---------------------------------------------------------------------------------------
def _dist_version(name: str):
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def versions() -> dict:
    import numpy
    import torch

    import repro

    try:
        import numba

        numba_v = numba.__version__
    except ImportError:  # pragma: no cover - numba is a dependency
        numba_v = None
    return {"python": platform.python_version(), "torch": torch.__version__, "numpy": numpy.__version__,
            "numba": numba_v, "highway_env": _dist_version("highway-env"), "repro": repro.__version__}


def _git(*args: str) -> str | None:
    """stdout of a git command run in the package's source directory, or None (no git, not a checkout)."""
    try:
        out = subprocess.run(["git", *args], cwd=_PACKAGE_DIR, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


_PACKAGE_DIR = Path(__file__).resolve().parent  # repro/


def git_sha() -> str | None:
    """``git rev-parse HEAD`` of the source tree holding this package, or None."""
    sha = (_git("rev-parse", "HEAD") or "").strip()
    return sha or None


def git_dirty() -> bool | None:
    """Whether the package source (``repro/``, untracked files included) differs from the commit ``git_sha``
    names; None outside a git checkout.  The run cache and docs do not count: they change while a sweep
    runs, the code that trains does not."""
    status = _git("--no-optional-locks", "status", "--porcelain", "--untracked-files=normal", "--", ".")
    return None if status is None else bool(status.strip())


def segment(from_episode: int) -> dict:
    """Provenance of one training segment (a start or a resume): the code and environment that trained
    the episodes from ``from_episode`` on (until the next segment's ``from_episode``)."""
    return {"from_episode": int(from_episode), "started": utc_now(), "git_sha": git_sha(), "git_dirty": git_dirty(),
            "versions": versions()}


def begin_segment(manifest: dict, from_episode: int) -> dict:
    """Append a resume's :func:`segment` to the manifest (a manifest from before segments gets its list now)."""
    manifest.setdefault("segments", []).append(segment(from_episode))
    return manifest


def machine() -> dict:
    return {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count()}


def utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def new_manifest(cfg) -> dict:
    return {
        "run_id": run_id(cfg),
        "name": run_name(cfg),
        "config": dataclasses.asdict(cfg),
        "config_hash": config_hash(cfg),
        "seed": cfg.seed,
        "status": RunStatus.RUNNING,
        "versions": versions(),
        "git_sha": git_sha(),
        "machine": machine(),
        "episodes_done": 0,
        "wall_time_s": 0.0,
        "steps_per_s": None,
        "created": utc_now(),
        "finished": None,
        "segments": [segment(0)],
    }


# --- reading ------------------------------------------------------------------------------------------
_RESTORE = "restore it (git checkout) or delete the run directory to start the run over"


def peek_manifest(run_dir) -> dict | None:
    """The run's manifest, or None when there is none or it is unreadable (a listing of the cache skips a
    foreign directory instead of failing on it)."""
    try:
        manifest = json.loads((Path(run_dir) / MANIFEST).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return manifest if isinstance(manifest, dict) else None


def read_manifest(run_dir) -> dict | None:
    """The run's manifest, or None when there is none (``DamagedFileError`` naming it when it is unreadable)."""
    p = Path(run_dir) / MANIFEST
    if not p.is_file():
        return None
    try:
        manifest = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DamagedFileError(p, f"not valid JSON: {first_line(e)}", _RESTORE) from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("config", {}), dict):
        raise DamagedFileError(p, "not a JSON object with a config object", _RESTORE)
    return manifest


def torch_load(path, fix: str):
    """``torch.load`` (weights only) of a run file; ``DamagedFileError`` saying ``fix`` when it is unreadable."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: {fix}")
    try:
        return torch.load(path, weights_only=True)
    except Exception:  # noqa: BLE001 - a truncated zip, garbage, a foreign pickle: torch's words mislead
        raise DamagedFileError(path, "truncated, or not a PyTorch weights file", fix) from None


def check_model(run_dir) -> None:
    """Raise ``DamagedFileError`` unless a trained run's model.pt loads (an eval-only run has none)."""
    manifest = read_manifest(run_dir)
    if manifest is not None and manifest.get("eval_only") is not True:
        weights = torch_load(Path(run_dir) / MODEL, "restore it (git checkout) or delete the run directory and "
                                                    "train the run again")
        if not isinstance(weights, dict):
            raise DamagedFileError(Path(run_dir) / MODEL, "not a state_dict", "restore it or train the run again")


def read_power_rows(run_dir) -> list[dict]:
    """The complete power-set rows of ``run_dir`` (test_power.csv, checked against the run contract)."""
    return read_run_csv(run_dir, POWER_CSV).to_dict("records")


def read_test_summary(run_dir, name: str = TEST_JSON) -> dict:
    """test.json (or another test summary ``name``) of a tested run (``DamagedFileError`` when unreadable)."""
    p = Path(run_dir) / name
    try:
        summary = json.loads(p.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DamagedFileError(p, f"not valid JSON: {first_line(e)}", retest_fix(run_dir)) from None
    if not isinstance(summary, dict):
        raise DamagedFileError(p, "not a JSON object", retest_fix(run_dir))
    return summary


# --- the run files' contract -------------------------------------------------------------------------
def retest_fix(run_dir) -> str:
    return f"re-test the run: repro eval --force {run_dir}"


def retrain_fix(run_dir) -> str:
    return f"restore it (git checkout) or delete {run_dir} and train the run again"


def _finished(status: RunStatus, manifest: dict) -> bool:
    """Training finished and made the training files (an evaluation-only run makes none)."""
    return status in (RunStatus.TRAINED, RunStatus.COMPLETE) and manifest.get("eval_only") is not True


def _tested(status: RunStatus, manifest: dict) -> bool:
    return status is RunStatus.COMPLETE


def _never(status: RunStatus, manifest: dict) -> bool:
    return False


def _undeclared(manifest: dict, run_dir: Path) -> None:
    return None


def rerecord_fix(run_dir) -> str:
    return f"delete it: repro sweep records the episode of {Path(run_dir).name} again"


def declared_in(summary: str):
    """Row count of a test file: the ``episodes`` its summary JSON declares (None without a summary; a damaged
    summary is a ``DamagedFileError``: the file's rows cannot be checked without it)."""

    def rows(manifest: dict, run_dir: Path) -> tuple[int, ...] | None:
        if not (run_dir / summary).is_file():
            return None
        episodes = read_test_summary(run_dir, summary).get("episodes")
        if not isinstance(episodes, int):
            raise _damaged(run_dir / summary, "no integer 'episodes'", retest_fix(run_dir))
        return (episodes,)

    return rows


def _power_rows(manifest: dict, run_dir: Path) -> tuple[int, ...]:
    """test_power.csv: the high-power test set's episodes (an evaluation-only run plays fewer)."""
    return (POWER_EPISODES_EVAL_ONLY if manifest.get("eval_only") is True else POWER_EPISODES,)


def power_fix(run_dir) -> str:
    return f"test it again: repro eval --test-set power --force {run_dir}"


def _eval_rows(manifest: dict, run_dir: Path) -> tuple[int, ...] | None:
    """evals.csv: ``eval_episodes`` rows per ``eval_every`` training episodes done; a running run's file may be
    one checkpoint ahead of its manifest (the trainer writes it just before)."""
    cfg = manifest.get("config", {})
    try:
        every, per = int(cfg["eval_every"]), int(cfg.get("eval_episodes", 3))
        if manifest.get("status") == RunStatus.COMPLETE:
            return (int(cfg["episodes"]) // every * per,)
        epochs = int(manifest.get("episodes_done", 0)) // every
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return None
    return epochs * per, (epochs + 1) * per


def _train_rows(manifest: dict, run_dir: Path) -> tuple[int, ...] | None:
    """train.csv.gz: one row per training episode (written when training finishes)."""
    try:
        return (int(manifest["config"]["episodes"]),) if manifest.get("status") == RunStatus.COMPLETE else None
    except (KeyError, TypeError, ValueError):
        return None


@dataclass(frozen=True)
class RunFile:
    """The contract of one kind of per-run CSV file: its columns, the row counts its run's manifest (or test
    summary) declares, whether a run of a status must have it, and the command that makes it again."""

    name: str
    columns: tuple[str, ...]
    rows: object  # (manifest, run_dir) -> accepted row counts, or None (not declared)
    required: object  # (status, manifest) -> bool
    fix: object  # run_dir -> the fix said in the error
    may_be_empty: tuple[str, ...] = ()  # columns whose cells may be empty (no learner update that episode)


RUN_FILES: dict[str, RunFile] = {f.name: f for f in (
    RunFile(TEST_CSV, TEST_COLUMNS, declared_in(TEST_JSON), _tested, retest_fix),
    RunFile(EVALS_CSV, EVAL_COLUMNS, _eval_rows, _finished, retrain_fix),
    RunFile(TRAIN_CSV, TRAIN_COLUMNS, _train_rows, _finished, retrain_fix, may_be_empty=("loss", "entropy")),
    RunFile(POLICY_EPISODE, POLICY_EPISODE_COLUMNS, _undeclared, _never, rerecord_fix),
    RunFile(POWER_CSV, TEST_COLUMNS, _power_rows, _never, power_fix),
)}
"""Every per-run CSV a reader reads, by file name: adding a kind of file is one entry here."""


def _damaged(path: Path, problem: str, fix: str) -> DamagedFileError:
    return DamagedFileError(path, problem, fix, state="damaged")


def read_run_csv(run_dir, name: str, manifest: dict | None = None, columns=None):
    """The frame of a run's CSV file ``name`` (a :data:`RUN_FILES` entry), checked against its contract:
    readable, every declared column, parseable values, the declared row count; ``DamagedFileError`` naming the
    file, what is wrong and the fix otherwise.  ``columns``: only these (after the whole file is checked)."""
    run_dir, spec = Path(run_dir), RUN_FILES[name]
    path, fix = run_dir / name, spec.fix(run_dir)
    manifest = read_manifest(run_dir) if manifest is None else manifest
    _, frame, _ = _memo_checked(path, spec, fix)
    accepted = spec.rows(manifest, run_dir) if manifest is not None else None
    if accepted is not None and len(frame) not in accepted:
        raise _damaged(path, f"{len(frame)} rows, its run declares {accepted[0]}", fix)
    return frame.copy() if columns is None else frame[list(columns)].copy()


def _memo_checked(path: Path, spec: RunFile, fix: str):
    """(memo key, checked frame, its size) of the file ``path``, parsed and checked once per process for the same
    bytes."""
    try:
        raw = path.read_bytes()
    except (FileNotFoundError, IsADirectoryError):
        raw = None
    except OSError as e:
        raise DamagedFileError(path, f"unreadable: {first_line(e)}", fix) from None
    if raw is None:
        raise DamagedFileError(path, "no such file", fix, state="missing")
    key = (str(path), len(raw), zlib.crc32(raw))  # the bytes themselves: an edit in place is a new key
    size = len(raw) * (8 if spec.name.endswith(".gz") else 1)
    frame = _CHECKED_FRAMES.get(key)
    if frame is None:
        frame = _checked_frame(path, raw, spec, fix)
        _CHECKED_FRAMES.put(key, frame, size)
    return key, frame, size


class _FrameMemo:
    """The checked frames of the run files this process has read, by their path and bytes (length and CRC-32, so
    a rewritten file is a new key), the least recently used dropped past ``max_bytes``.  A command that reads a
    run's file twice (``repro compare``: a table, then the claims ledger) parses and checks it once; readers get
    copies, so none can change another's."""

    def __init__(self, max_bytes: int = 1 << 30):
        import collections

        self.max_bytes, self.bytes, self._frames = max_bytes, 0, collections.OrderedDict()

    def get(self, key):
        kept = self._frames.get(key)
        if kept is None:
            return None
        self._frames.move_to_end(key)
        return kept[0]

    def put(self, key, frame, size: int) -> None:
        """Keep ``frame`` under ``key``; ``size``: its bytes, about (the file's text length: a numeric frame holds
        about as many bytes as its CSV text, and pandas' own count costs more than the read)."""
        if size > self.max_bytes or key in self._frames:
            return
        self._frames[key] = frame, size
        self.bytes += size
        while self.bytes > self.max_bytes:
            _, (_, old_size) = self._frames.popitem(last=False)
            self.bytes -= old_size


_CHECKED_FRAMES = _FrameMemo()


def in_worker_processes(fn, jobs: list, min_jobs_per_worker: int, workers: int | None = None) -> list:
    """``fn`` of every job in forked worker processes, one per core (default), in job order; [] when there are too
    few jobs for the workers to pay for themselves (the caller then does them in turn).  For reading run files:
    parsing a CSV holds the GIL, so threads would not overlap it.  fork: the workers inherit the imported modules,
    and ``fn`` must run only numpy / pandas code (no threads of ours)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    workers = workers or os.cpu_count() or 1
    if workers < 2 or len(jobs) < min_jobs_per_worker * workers:
        return []
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
        return list(pool.map(fn, jobs, chunksize=max(1, len(jobs) // (4 * workers))))


def prefetch_run_files(files, workers: int | None = None) -> None:
    """Read and check the run files ``files`` ((RunRecord, file name) pairs) in worker processes
    (:func:`in_worker_processes`) into this process's memo, so the readers that follow find them parsed.  A damaged
    or missing file is left for its reader to report."""
    jobs = list({(str(rec.path), name): (str(rec.path), name) for rec, name in files
                 if (rec.path / name).is_file()}.values())
    for done in in_worker_processes(_read_in_worker, jobs, min_jobs_per_worker=8, workers=workers):
        if done is not None:
            _CHECKED_FRAMES.put(*done)


def _read_in_worker(job):
    """A worker's read and check of one run file: (memo key, checked frame, size), or None for a damaged file (its
    row count is its reader's check)."""
    run_dir, name = job
    spec = RUN_FILES[name]
    try:
        return _memo_checked(Path(run_dir) / name, spec, spec.fix(Path(run_dir)))
    except DamagedFileError:
        return None


def _checked_frame(path: Path, raw: bytes, spec: RunFile, fix: str):
    """The frame of one run file's bytes ``raw``: readable, with every declared column and parseable values (its
    row count is the caller's check: it depends on the manifest)."""
    import pandas as pd

    name = spec.name
    try:
        text = csv_bytes_text(path, raw)
    except (OSError, EOFError, ValueError) as e:  # gzip's EOFError / BadGzipFile, zlib.error, not UTF-8
        raise DamagedFileError(path, f"truncated or not {'gzip' if name.endswith('.gz') else 'text'}: "
                                     f"{first_line(e)}", fix) from None
    except Exception as e:  # noqa: BLE001 - zlib.error is not a ValueError
        raise DamagedFileError(path, f"truncated or corrupt: {first_line(e)}", fix) from None
    try:
        frame = pd.read_csv(io.StringIO(text), low_memory=False)  # one pass: the same values, less time
    except (ValueError, pd.errors.EmptyDataError, pd.errors.ParserError) as e:
        raise DamagedFileError(path, f"not a CSV table: {first_line(e)}", fix) from None
    missing = [c for c in spec.columns if c not in frame.columns]
    if missing:
        raise _damaged(path, f"no column {', '.join(missing)}", fix)
    for c in spec.columns:
        if (row := _first_bad_value(frame[c], c in spec.may_be_empty)) is not None:
            raise _damaged(path, f"column {c}: row {row} is not a number", fix)
    return frame


def _first_bad_value(col, may_be_empty: bool = False) -> int | None:
    """The 1-based data row of a column's first non-numeric (or, unless ``may_be_empty``, empty) cell; True and
    False count as numbers."""
    import pandas as pd

    if pd.api.types.is_numeric_dtype(col) and (may_be_empty or not col.isna().any()):  # bools are numeric
        return None
    text = col.astype(str)
    ok = (col.isna() & may_be_empty) | (pd.to_numeric(text, errors="coerce").notna() | text.isin(("True", "False")))
    bad = (~ok).to_numpy().nonzero()[0]
    return int(bad[0]) + 1 if len(bad) else None


def model_sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def validate_run(run_dir) -> list[DamagedFileError]:
    """Every damaged file of a run directory, checked against its manifest: the manifest itself, each
    :data:`RUN_FILES` file the run's status requires (or that is there), test.json, model.pt (it loads, and
    matches the manifest's ``model_sha256`` when it records one); [] for an intact run."""
    run_dir = Path(run_dir)
    try:
        manifest = read_manifest(run_dir)
    except DamagedFileError as e:
        return [e]
    if manifest is None:
        return [DamagedFileError(run_dir / MANIFEST, "no such file", _RESTORE, state="missing")]
    status = status_of(manifest, run_dir)
    out = []
    if manifest.get("status") == RunStatus.COMPLETE and manifest.get("eval_only") is not True \
            and not (run_dir / MODEL).is_file():
        out.append(DamagedFileError(run_dir / MODEL, "no such file, its manifest says complete",
                                    retrain_fix(run_dir), state="missing"))
    elif _finished(status, manifest):
        try:
            check_model(run_dir)
            if manifest.get("model_sha256") and model_sha256(run_dir / MODEL) != manifest["model_sha256"]:
                out.append(_damaged(run_dir / MODEL, "its SHA-256 differs from the manifest's model_sha256",
                                    retrain_fix(run_dir)))
        except DamagedFileError as e:
            out.append(e)
    if (run_dir / TEST_JSON).is_file():
        try:
            read_test_summary(run_dir)
        except DamagedFileError as e:
            out.append(e)
    for name, spec in RUN_FILES.items():
        if spec.required(status, manifest) or (run_dir / name).is_file():
            try:
                read_run_csv(run_dir, name, manifest)
            except DamagedFileError as e:
                out.append(e)
    return list({e.path: e for e in reversed(out)}.values())[::-1]  # a file once (test.json: its own, test.csv's)


class RunLockedError(ReproUsageError):
    """Another process is training in the run directory."""


@contextlib.contextmanager
def training_lock(run_dir):
    """Hold the run directory's exclusive lock (``.lock``, with the holder's pid) while training in it.

    ``flock`` dies with its process, so a killed training leaves no stale lock; the file is removed on exit.
    A lock file unlinked by its holder between our open and our lock is retried on the new file."""
    import fcntl

    path = Path(run_dir) / LOCK
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise RunLockedError(f"{run_dir} is being trained by another process (pid {holder}): wait for it "
                                 "to finish or stop it") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        os.close(fd)


def lock_holder(run_dir) -> int | None:
    """The pid of the live process training in ``run_dir`` (its lock file's), or None.  Reads the pid without
    taking the lock (a reader holding it even briefly would make a trainer starting then fail)."""
    try:
        pid = int((Path(run_dir) / LOCK).read_text().strip())
        os.kill(pid, 0)
    except PermissionError:  # alive, another user's
        return pid
    except (OSError, ValueError):  # no lock file, no pid in it, no such process (a killed training's stale file)
        return None
    return pid


def read_own_manifest(run_dir, cfg) -> dict | None:
    """The manifest of ``run_dir`` (None for a new run), after checking it holds ``cfg``'s run."""
    manifest = read_manifest(run_dir)
    if manifest is not None and manifest.get("config_hash") != config_hash(cfg):
        raise ValueError(f"{run_dir} holds run {manifest.get('run_id')}, not {run_id(cfg)}")
    return manifest


@dataclass
class RunRecord:
    """A run directory as the readers see it (figures, tables, ``INDEX.csv``): its manifest and its files."""

    run_id: str
    path: Path
    manifest: dict

    @classmethod
    def read(cls, run_dir) -> RunRecord | None:
        """The record of ``run_dir``, or None when it holds no readable manifest (:func:`peek_manifest`)."""
        manifest = peek_manifest(run_dir)
        return None if manifest is None else cls(manifest.get("run_id", Path(run_dir).name), Path(run_dir), manifest)

    @property
    def config(self) -> dict:
        return self.manifest.get("config", {})

    @property
    def status(self) -> RunStatus:
        return status_of(self.manifest, self.path)

    @property
    def parent_id(self) -> str | None:
        p = self.config.get("init_from")
        return Path(str(p)).name if p else None

    def test_summary(self) -> dict | None:
        return read_test_summary(self.path) if (self.path / TEST_JSON).exists() else None

    def read_file(self, name: str, columns=None):
        """A run file of :data:`RUN_FILES`, checked against its contract (``DamagedFileError``); a file the run's
        status does not require and that is not there reads as an empty frame."""
        import pandas as pd

        spec = RUN_FILES[name]
        if not (self.path / name).exists() and not spec.required(self.status, self.manifest):
            return pd.DataFrame(columns=list(columns or spec.columns))
        return read_run_csv(self.path, name, self.manifest, columns)

    def test_episodes(self):
        return self.read_file(TEST_CSV)

    def power_episodes(self):
        """The high-power test set's episodes (test_power.csv, checked against its contract), or None when the run
        has none yet."""
        return self.read_file(POWER_CSV) if (self.path / POWER_CSV).exists() else None

    def evals(self):
        return self.read_file(EVALS_CSV)

    def train_log(self, columns=None):
        return self.read_file(TRAIN_CSV, columns)
