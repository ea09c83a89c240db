"""The algorithms of the suite: ONE table (plain data, no torch), read by the configs, the sweep, the run
ids, the figures and the CLI.

Each entry names the module that trains (``train``) and tests it, its config dataclass (torch-free, in
``repro.algos.config``), whether it is evaluated only (the MPC has no training loop), whether it is one of
the paper's MARL benchmarks (§V-D, DECISIONS.md §5), whether it has the standard / coded variants, its
label in the paper's tables and figures, its colour (a seaborn palette index of the authors' plot
script, reference-code.md §7.8; None = the figure's own), and the library whose own loop trains it (an
algorithm of another library, repro.interop; empty for ours, trained by repro.algos.trainer).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class Algorithm:
    name: str
    label: str
    module: str  # has ``train(cfg, run_dir)`` (and ``load_policy``), or its own ``test_run`` (eval-only)
    config: str  # the config dataclass's name in repro.algos.config
    eval_only: bool = False  # no training loop: tested only, training budgets do not apply
    benchmark: bool = False  # a MARL benchmark of Table III / Fig. 13-14
    variants: bool = False  # standard / coded implementations (DECISIONS.md §5, revised)
    colour: int | None = None
    library: str = ""  # trained by another library's loop (repro.interop; no checkpoint); "": our trainer

    def load_module(self):
        return importlib.import_module(self.module)


ALGORITHMS: dict[str, Algorithm] = {a.name: a for a in (
    Algorithm("ma2c", "MA2C", "repro.algos.ma2c", "TrainConfig", colour=3),
    Algorithm("maa2c", "MAA2C", "repro.algos.maa2c", "MAA2CConfig", benchmark=True, colour=0),
    Algorithm("mappo", "MAPPO", "repro.algos.mappo", "MAPPOConfig", benchmark=True, variants=True, colour=2),
    Algorithm("maacktr", "MAACKTR", "repro.algos.maacktr", "MAACKTRConfig", benchmark=True, variants=True,
              colour=5),
    Algorithm("mpc", "MPC", "repro.algos.mpc", "MPCConfig", eval_only=True),
    # an independent library's MAPPO on our env (issue 30, docs/interop.md): trained with the interop extra,
    # tested (and drawn) like any other run without it
    Algorithm("benchmarl-mappo", "MAPPO (BenchMARL)", "repro.interop.benchmarl_mappo", "BenchMARLMAPPOConfig",
              colour=4, library="benchmarl"),
)}
TRAINED = tuple(n for n, a in ALGORITHMS.items() if not a.eval_only)
TRAINED_HERE = tuple(n for n in TRAINED if not ALGORITHMS[n].library)  # by repro.algos.trainer
BENCHMARKS = tuple(n for n, a in ALGORITHMS.items() if a.benchmark)
WITH_VARIANTS = tuple(n for n, a in ALGORITHMS.items() if a.variants)
EVAL_ONLY = frozenset(n for n, a in ALGORITHMS.items() if a.eval_only)


def get(name: str) -> Algorithm:
    """The table entry of ``name`` (ValueError naming the choices otherwise)."""
    try:
        return ALGORITHMS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown algo {name!r}; choose one of {', '.join(ALGORITHMS)}") from None
