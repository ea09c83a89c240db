"""One-off migrations of cached run directories to the current run-file layout (never by retraining).

``python -m repro.experiments.migrate [DATA_DIR]`` applies every migration to every run of the cache; each
is idempotent (a migrated run is left as it is) and rewrites files atomically.

- :func:`move_wall_clock_columns`: runs written before timing.json existed carry the wall-clock column
  ``supervisor_ms`` in train.csv.gz, evals.csv and test.csv and ``supervisor_ms_mean`` in test.json. The
  column is cut out of the text (every other byte stays as written, so the files equal what the current code
  writes) and its means move to timing.json (sections ``train``, ``evals``, ``test``), as the current
  training and test write them.
"""

from __future__ import annotations

import gzip
import json
import sys
from pathlib import Path

from repro import runs


def _cut_columns(text: str, names) -> tuple[str, dict]:
    """(CSV text without the columns ``names``, {name: [float values]}); the files hold no quoted fields."""
    lines = text.split("\n")
    header = lines[0].split(",")
    cut = [i for i, h in enumerate(header) if h in names]
    if not cut:
        return text, {}
    values = {header[i]: [] for i in cut}
    out = []
    for k, line in enumerate(lines):
        if not line:
            out.append(line)
            continue
        fields = line.split(",")
        if k > 0:
            for i in cut:
                values[header[i]].append(float(fields[i]))
        out.append(",".join(f for i, f in enumerate(fields) if i not in cut))
    return "\n".join(out), values


def _means(values: dict) -> dict:
    return {f"{k}_mean": (sum(v) / len(v) if v else None) for k, v in values.items()}


def move_wall_clock_columns(run_dir: Path | str) -> bool:
    """Move the wall-clock columns of one run into timing.json; True if anything changed."""
    run_dir = Path(run_dir)
    names = runs.WALL_CLOCK_METRICS
    timing, changed = {}, False
    for fname, section in ((runs.TRAIN_CSV, "train"), (runs.EVALS_CSV, "evals"), (runs.TEST_CSV, "test")):
        path = run_dir / fname
        if not path.is_file():
            continue
        text = runs.read_csv_text(path)
        new, values = _cut_columns(text, names)
        if not values:
            continue
        data = new.encode()
        if fname.endswith(".gz"):
            data = gzip.compress(data, compresslevel=6, mtime=0)  # as runs.atomic_write_csv writes it
        timing[section] = _means(values)
        runs.atomic_write_bytes(path, data)
        changed = True
    test_json = run_dir / runs.TEST_JSON
    if test_json.is_file():
        summary = json.loads(test_json.read_text())
        old = {f"{k}_mean": summary.pop(f"{k}_mean") for k in names if f"{k}_mean" in summary}
        if old:
            timing.setdefault("test", old)
            runs.atomic_write_json(test_json, summary)
            changed = True
    if timing:
        runs.update_timing(run_dir, **timing)
    return changed


MIGRATIONS = (move_wall_clock_columns,)


def migrate(data_dir: Path | str) -> list[str]:
    """Apply every migration to every finished run of ``data_dir``; the ids of the runs changed. Runs still
    training are skipped (their writer may be older code): migrate again once they finish."""
    runs_dir = Path(data_dir) / "runs"
    changed = []
    for d in sorted(runs_dir.iterdir()) if runs_dir.is_dir() else []:
        m = runs.read_manifest(d) if (d / runs.MANIFEST).is_file() else None
        if m is None or m.get("status") != runs.RunStatus.COMPLETE:
            continue
        if any([migration(d) for migration in MIGRATIONS]):
            changed.append(d.name)
    return changed


if __name__ == "__main__":  # pragma: no cover - exercised through migrate() in the tests
    done = migrate(sys.argv[1] if len(sys.argv) > 1 else "data")
    print(f"{len(done)} runs migrated")
