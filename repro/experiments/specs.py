"""Run specifications: the experiment grid as plain, hashable data (no torch import).

A ``RunSpec`` carries the fields of ``repro.algos.ma2c.TrainConfig`` that the paper's artifacts vary;
every other hyperparameter keeps the TrainConfig default. A curriculum run names its parent ``RunSpec``
(``parent``); the sweep turns that into ``TrainConfig.init_from`` = the parent's run directory. Two
artifacts that declare equal specs share one run.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from repro.algorithms import EVAL_ONLY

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


# The TrainConfig fields a spec pins (everything else stays at the TrainConfig default).
KEY_FIELDS = ("algo", "mode", "seed", "reward", "w_c", "tn", "episodes", "eval_every", "eval_episodes",
              "backend")


@dataclass(frozen=True)
class RunSpec:
    algo: str = "ma2c"
    mode: str = "easy"
    seed: int = 0
    reward: str = "local"
    w_c: float = 200.0
    tn: int | None = None
    episodes: int = BUDGETS["full"].episodes
    eval_every: int = BUDGETS["full"].eval_every
    eval_episodes: int = BUDGETS["full"].eval_episodes
    backend: str = "fast"
    parent: RunSpec | None = None
    # further TrainConfig overrides as sorted (name, value) pairs, e.g. (("masking", False),)
    extra: tuple[tuple[str, Any], ...] = field(default=())

    @property
    def name(self) -> str:
        """Human-readable label (not the run id, which also hashes every hyperparameter)."""
        parts = [self.algo, self.mode, self.reward, f"wc{self.w_c:g}"]
        if self.tn is not None:
            parts.append(f"tn{self.tn}")
        if self.parent is not None:
            parts.append("cl")
        parts += [f"{k}{v}" for k, v in self.extra]
        parts.append(f"s{self.seed}")
        return "-".join(parts)

    def with_budget(self, budget: str | Budget) -> RunSpec:
        b = get_budget(budget)
        parent = self.parent.with_budget(b) if self.parent is not None else None
        if self.algo in EVAL_ONLY:
            return dataclasses.replace(self, parent=parent, episodes=0)
        return dataclasses.replace(self, parent=parent, episodes=b.episodes, eval_every=b.eval_every,
                                   eval_episodes=b.eval_episodes)

    def key(self) -> tuple:
        """Identity used to find this run among cached manifests without computing the run id."""
        own = tuple(_norm(k, getattr(self, k)) for k in KEY_FIELDS)
        return own + (tuple(sorted(self.extra)), self.parent.key() if self.parent is not None else None)

    def lineage(self) -> list[RunSpec]:
        """Ancestors first, then this spec."""
        return (self.parent.lineage() if self.parent is not None else []) + [self]


def _norm(name: str, value):
    if value is None:
        return None
    if name == "w_c":
        return float(value)
    if name in ("seed", "tn", "episodes", "eval_every", "eval_episodes"):
        return int(value)
    return str(value)


def topological(specs) -> list[RunSpec]:
    """Unique specs, parents before children, otherwise in the order given."""
    seen: dict[RunSpec, None] = {}
    for spec in specs:
        for s in spec.lineage():
            seen.setdefault(s, None)
    return list(seen)
