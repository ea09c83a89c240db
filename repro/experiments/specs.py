"""Run specifications: the experiment grid as plain, hashable data (no torch import).

A ``RunSpec`` holds the config of one run (its algorithm's config class, ``repro.algos.config``: every field
a declaration does not set keeps that class's default) and, for a curriculum run, its parent ``RunSpec``
(``parent``); ``train_config`` turns the parent into the config's ``init_from`` = the parent's run directory
under a data directory.  Its name and run id are the run contract's (``repro.runs``).  Two artifacts that
declare equal specs share one run.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

from repro import algorithms, runs

if TYPE_CHECKING:
    from repro.algos.config import RunConfig

SEEDS = (0, 2000, 2021)


@dataclass(frozen=True)
class Budget:
    name: str
    episodes: int
    eval_every: int
    eval_episodes: int = 3


BUDGETS = {
    "full": Budget("full", episodes=20_000, eval_every=200),
    # a few hundred episodes: enough to exercise every file of a run directory (2 evaluation points)
    "smoke": Budget("smoke", episodes=400, eval_every=200),
}


def get_budget(budget: str | Budget) -> Budget:
    if isinstance(budget, Budget):
        return budget
    try:
        return BUDGETS[budget]
    except KeyError:
        raise ValueError(f"unknown budget {budget!r}; choose one of {sorted(BUDGETS)}") from None


def default_data_dir(budget: str | Budget) -> Path:
    """Full runs live in the committed cache (the checkout's ``data/``, or ``$REPRO_DATA_DIR``: see
    ``repro.paths``); anything else in the git-ignored ``runs/<budget>`` of the checkout."""
    from repro import paths

    name = get_budget(budget).name
    return paths.data_dir() if name == "full" else paths.local("runs") / name


@dataclass(frozen=True)
class RunSpec:
    """One run of the grid: its config (``init_from`` None: a curriculum parent is ``parent``) and its parent.

    Hashable by value although configs are not (they are plain mutable dataclasses): never mutate a spec's
    config, make a new spec (``dataclasses.replace``)."""

    config: RunConfig
    parent: RunSpec | None = None

    def __post_init__(self):
        if self.config.init_from is not None:
            raise ValueError("a RunSpec's curriculum parent is its parent spec, not the config's init_from")

    def __hash__(self):
        return hash((type(self.config), tuple(vars(self.config).values()), self.parent))

    def train_config(self, data_dir: Path | str = Path("data")) -> RunConfig:
        """A copy of the config to train: ``init_from`` = the parent's run directory under ``data_dir``."""
        parent_dir = None if self.parent is None else str(Path(data_dir) / "runs" / self.parent.run_id)
        return dataclasses.replace(self.config, init_from=parent_dir)

    @cached_property
    def run_id(self) -> str:
        """The run directory's name (``repro.runs.run_id``: independent of the data directory)."""
        return runs.run_id(self.train_config())

    @property
    def name(self) -> str:
        """The run's readable name (``repro.runs.run_name``: the run id without its hash)."""
        return runs.run_name(self.train_config())

    def with_budget(self, budget: str | Budget) -> RunSpec:
        b = get_budget(budget)
        parent = self.parent.with_budget(b) if self.parent is not None else None
        config = self.config
        if algorithms.get(self.config.algo).learns:  # an evaluation-only run trains no episodes at any budget
            config = dataclasses.replace(config, episodes=b.episodes, eval_every=b.eval_every,
                                         eval_episodes=b.eval_episodes)
        return RunSpec(config, parent)

    def lineage(self) -> list[RunSpec]:
        """Ancestors first, then this spec."""
        return (self.parent.lineage() if self.parent is not None else []) + [self]


def topological(specs) -> list[RunSpec]:
    """Unique specs, parents before children, otherwise in the order given."""
    seen: dict[RunSpec, None] = {}
    for spec in specs:
        for s in spec.lineage():
            seen.setdefault(s, None)
    return list(seen)
