"""The documents the code cites are in the project: every ``*.md`` a module of repro/ names resolves to a file of
the checkout (docs/, docs/spec/ or the path as written), and docs/spec/ is the spec as the steering side wrote it."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CITED = re.compile(r"\b[\w./-]+\.md\b")


def _resolves(name: str) -> bool:
    tail = name.removeprefix("spec/")
    return any((base / p).is_file() for base in (ROOT, ROOT / "docs", ROOT / "docs" / "spec") for p in (name, tail))


def test_every_cited_document_is_in_the_project():
    missing = {}
    for path in sorted((ROOT / "repro").rglob("*.py")):
        for name in set(CITED.findall(path.read_text())):
            if name.startswith("paper_figures/"):  # generated artifacts, named by pattern (tableN.md)
                continue
            if not _resolves(name):
                missing.setdefault(name, []).append(path.relative_to(ROOT).as_posix())
    assert missing == {}


SHARED = ROOT.parent / "shared" / "spec"


@pytest.mark.skipif(not SHARED.is_dir(), reason="the steering side's spec folder is not beside this checkout")
def test_the_spec_copies_are_current():
    for name in ("DECISIONS.md", "reference-code.md", "highway-env-1.12-vs-fork.md"):
        assert (ROOT / "docs" / "spec" / name).read_bytes() == (SHARED / name).read_bytes(), \
            f"docs/spec/{name} differs from {SHARED / name}: copy it again"
