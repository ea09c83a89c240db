"""Paper figures and tables, drawn from the run cache only.

``figure(8)`` writes ``paper_figures/fig08.{png,pdf,csv}``, ``table(2)`` writes
``paper_figures/table2.{csv,md,tex}``; the CSVs hold the plotted/tabulated numbers, which is what CI
compares. A missing run raises ``MissingRunsError`` (message: the missing runs and the ``repro sweep``
command that makes them); ``allow_partial=True`` draws what exists and lists the rest in ``.missing``.
Imports stay lazy and torch-free so a figure takes a second or two from a fresh clone; the scene figures that
replay a cached policy (Fig. 1, 5, 6: :mod:`repro.figures.scenes`) import torch only without an action log, and
they and Fig. 4 (:mod:`repro.figures.schematics`, the network) compute their frame once per version of the code
and of the run's files (:mod:`repro.figures.memo`, in the user cache).  The drawn figures (Fig. 1, 2, 4-7)
build their frame in a forked child while the drawing process imports matplotlib, and every figure writes its
PDF in a forked child while it writes the PNG (:mod:`repro.figures.overlap`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from repro import runs
from repro.experiments import registry
from repro.experiments.errors import MissingRunsError, NotBuildableError, ReproUsageError, UnknownArtifactError
from repro.experiments.specs import default_data_dir
from repro.runs import RunStatus

__all__ = ["Built", "MissingRunsError", "NotBuildableError", "build", "figure", "figure_list",
           "print_figure_list", "table"]


class Built(list):
    """The written paths; ``missing`` names the runs left out (allow_partial)."""

    missing: list[str]

    def __init__(self, paths, missing=()):
        super().__init__(paths)
        self.missing = list(missing)


def default_out(budget: str) -> Path:
    """Full-budget outputs go to the committed ``paper_figures/``; others next to their git-ignored runs."""
    from repro import paths
    from repro.experiments.specs import get_budget

    return paths.local("paper_figures") if get_budget(budget).name == "full" else default_data_dir(budget) / \
        "paper_figures"


def stem(art: registry.Artifact) -> str:
    if art.kind == "figure" and art.id[3:].isdigit():
        return f"fig{int(art.id[3:]):02d}"
    return art.id


def cache_dir(budget: str, data_dir=None) -> Path:
    """The run cache to draw from (default: the budget's); the full budget's (the committed cache) must exist:
    without it, "these runs are missing, sweep them" would be the wrong advice."""
    from repro import paths
    from repro.experiments.specs import get_budget

    data_dir = Path(data_dir) if data_dir is not None else default_data_dir(budget)
    return paths.cached_data_dir(data_dir) if get_budget(budget).name == "full" else data_dir


def _paths(budget, out, data_dir, need_data: bool = True):
    """(output directory, run cache or None when the artifact needs none)."""
    out = Path(out) if out is not None else default_out(budget)
    if out.exists() and not out.is_dir():
        raise ReproUsageError(f"--out {out} is a file, not a directory")
    return out, cache_dir(budget, data_dir) if need_data else None


def figure(n, budget: str = "full", out: Path | None = None, allow_partial: bool = False,
           data_dir: Path | None = None, running: bool | None = None) -> Built:
    """Draw figure ``n`` (int or "fig8") into ``out``; returns [png, pdf, csv].

    ``running``: training curves also draw runs still training (default: with ``allow_partial``, to watch a
    sweep); False draws finished runs only, as the committed outputs are."""
    from repro.experiments.results import curve_frame, find_runs
    from repro.figures import draw, scenes, schematics
    from repro.figures.style import paper_style, save

    art = registry.get(n, "figure")
    if art.kind != "figure":
        raise UnknownArtifactError(f"{art.id} is a table; use table()")
    out, data_dir = _paths(budget, out, data_dir, need_data=art.source != "analytic")
    missing: list[str] = []
    if art.source == "not_buildable":
        raise NotBuildableError(f"{art.id} is not buildable yet: {art.reason}")
    if art.metric in scenes.SCENE_METRICS + schematics.METRICS:
        return _drawn_figure(art, budget, out, data_dir)
    if art.source == "analytic":
        df = draw.merging_cost_frame()
        render = draw.merging_cost
    elif art.metric == "policy":
        df, missing = _policy_episode(art, budget, data_dir, allow_partial)
        render = draw.policy
    elif art.metric == "aggregate":
        from repro.figures import aggregate

        found = find_runs(art, budget, data_dir, allow_partial, need=RunStatus.COMPLETE)
        missing = found.missing
        df = aggregate.aggregate_frame(art, found)

        def render(d, plt):
            return aggregate.draw(art, d, plt)
    else:
        found = find_runs(art, budget, data_dir, allow_partial, need=RunStatus.TRAINED, running=running)
        missing = found.missing
        df = curve_frame(art, found)

        def render(d, plt):
            return draw.curves(art, d, plt)

    csv = _write_csv(df, out, art)
    with paper_style() as plt:
        paths = save(render(df, plt), out, stem(art))
    _report(art.id, missing)
    return Built(paths + [csv], missing)


def _write_csv(df, out: Path, art: registry.Artifact) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    return runs.atomic_write_text(out / f"{stem(art)}.csv",
                                  df.to_csv(index=False, float_format="%.6f", lineterminator="\n"))


def _drawn_figure(art: registry.Artifact, budget: str, out: Path, data_dir) -> Built:
    """A figure drawn from the simulator or the code (:mod:`repro.figures.scenes`, :mod:`repro.figures.schematics`):
    its frame built in a forked child (:mod:`repro.figures.overlap`) while this process imports what it needs
    next, matplotlib and pandas (the frame comes back pickled) and the PDF backend (inherited by the PDF writer
    of :func:`~repro.figures.style.save`): in a fresh process the imports take no time of their own."""
    from repro.figures import scenes, schematics
    from repro.figures.overlap import in_child
    from repro.figures.style import paper_style, save

    builder = scenes.build if art.metric in scenes.SCENE_METRICS else schematics.build
    # a process that has drawn before (a notebook, a test session) has no import to overlap; one that has torch
    # builds in turn (OpenMP's threads do not survive a fork, and Fig. 4 builds its network with torch there)
    if "matplotlib.pyplot" in sys.modules or "torch" in sys.modules:
        def wait():
            return builder(art, budget, data_dir)
    else:
        wait = in_child(builder, art, budget, data_dir)
    with paper_style() as plt:
        import matplotlib.backends.backend_pdf  # noqa: F401 - imported here, while the child builds
        import pandas  # noqa: F401

        df, render = wait()
        csv = _write_csv(df, out, art)
        paths = save(render(df, plt), out, stem(art))
    return Built(paths + [csv])


def _policy_episode(art, budget, data_dir, allow_partial):
    from repro.experiments.results import find_runs, sweep_command

    found = find_runs(art, budget, data_dir, allow_partial=False, need=RunStatus.COMPLETE)
    rec = next(iter(found.records.values()))[0]
    f = rec.path / runs.POLICY_EPISODE
    if not f.exists():
        raise MissingRunsError(art.id, [f"{rec.run_id}/{f.name}"], 1, sweep_command(art.id, budget, data_dir),
                               data_dir)
    return rec.read_file(runs.POLICY_EPISODE), []


def table(n, budget: str = "full", out: Path | None = None, allow_partial: bool = False,
          data_dir: Path | None = None, show: bool = True) -> Built:
    """Tabulate table ``n`` (int or "table2") into ``out``; returns [csv, md, tex] and prints it."""
    from repro.experiments.results import find_runs, table_frame
    from repro.figures import tables

    art = registry.get(n, "table")
    if art.kind != "table":
        raise UnknownArtifactError(f"{art.id} is a figure; use figure()")
    out, data_dir = _paths(budget, out, data_dir)
    if art.metric == "claims":  # the claims ledger: every part scored, parts not cached yet say so
        from repro.experiments import claims

        df = claims.ledger_frame(data_dir, budget)
        paths = claims.write(df, out)
        if show:
            from rich.console import Console

            Console().print(claims.summary_line(df))
        return Built(paths)
    found = find_runs(art, budget, data_dir, allow_partial, need=RunStatus.COMPLETE)
    if art.metric == "leaderboard":  # the declared methods and every other algorithm of the cache
        import pandas as pd

        from repro.experiments.leaderboard import leaderboard_frame
        from repro.figures import leaderboard as writer

        df = pd.concat([leaderboard_frame(data_dir, m, budget, art.test_set, artifact=art.id)
                        for m in dict.fromkeys(g.mode for g in art.groups)], ignore_index=True)
    elif art.metric == "aggregate":  # IQM and probability of improvement over runs (rliable)
        from repro.figures import aggregate as writer

        df = writer.aggregate_frame(art, found)
    else:
        writer, df = tables, table_frame(art, found)
    paths = writer.write(art, df, out, found.missing)
    if show:
        from rich.console import Console

        Console().print(writer.rich_table(art, df))
    _report(art.id, found.missing)
    return Built(paths, found.missing)


def build(artifact_id: str, **kw) -> Built:
    art = registry.get(artifact_id)
    return (figure if art.kind == "figure" else table)(art.id, **kw)


def _report(artifact_id: str, missing) -> None:
    if missing:
        from rich.console import Console

        Console(stderr=True).print(f"[yellow]{artifact_id}: drawn without {len(missing)} missing runs:[/] "
                                   + ", ".join(missing), soft_wrap=True)


# figures drawn from a run's final test (its test episodes replayed or recorded), not from its training
TESTED_METRICS = ("policy", "scene", "conflict", "margins", "aggregate")  # drawn from tested runs


@dataclass(frozen=True)
class ArtifactStatus:
    id: str
    kind: str
    title: str
    paper: str
    status: str  # complete | partial k of n | not run (0 of n) | analytic | not buildable: ...
    cached: int
    total: int


def figure_list(budget: str = "full", data_dir: Path | None = None) -> list[ArtifactStatus]:
    """Every artifact with its cache status."""
    from repro.experiments.cache import Cache

    data_dir = Path(data_dir) if data_dir is not None else default_data_dir(budget)
    cache = Cache(data_dir)
    out = []
    for a in registry.ARTIFACTS.values():
        specs = [s.with_budget(budget) for s in a.specs()]
        ok = {RunStatus.COMPLETE} if a.kind == "table" or a.metric in TESTED_METRICS else \
            {RunStatus.COMPLETE, RunStatus.TRAINED}
        k = sum(1 for s in specs if (r := cache.find(s)) is not None and r.status in ok)
        n = len(specs)
        if a.source == "analytic":
            status = "analytic"
        elif k == n and n:
            status = "complete"
        else:
            try:
                registry.check_buildable(a)
                status = f"partial {k} of {n}" if k else f"not run (0 of {n})"
            except NotBuildableError as e:
                status = f"not buildable ({k} of {n} cached): " + str(e).split(": ", 1)[-1]
        out.append(ArtifactStatus(a.id, a.kind, a.title, a.paper, status, k, n))
    return out


def figure_list_table(statuses):
    from rich.table import Table

    t = Table("artifact", "paper", "title", "status")
    for s in statuses:
        t.add_row(s.id, s.paper, s.title, s.status)
    return t


def print_figure_list(budget: str = "full", data_dir: Path | None = None,
                      console=None) -> list[ArtifactStatus]:
    """Print every artifact with its cache status (``repro figure list``); returns the statuses."""
    from rich.console import Console

    statuses = figure_list(budget, cache_dir(budget, data_dir))
    (console or Console()).print(figure_list_table(statuses))
    return statuses
