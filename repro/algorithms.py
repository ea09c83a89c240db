"""The algorithms of the suite: ONE table (plain data, no torch), the interface every layer reaches an
algorithm through -- the configs, the trainer and the test, the sweep, the run ids, the figures, the CLI.

Each row (:class:`Algorithm`) declares its config dataclass, its entry points and its capabilities; the
entry points are import paths ``"module:name"``, resolved when used (so reading the table imports no
algorithm, nor torch):

- ``config``: its torch-free config dataclass (a ``repro.algos.config.RunConfig``; field docstrings are the
  CLI help of ``repro train``);
- ``train(cfg, run_dir, progress=True, stop_after=None) -> run_dir``: writes the run directory (an
  evaluation-only one just its complete manifest);
- ``policy(model_path)``: the trained policy, ``act(obs, mask, uniforms) -> actions``, that the suite's own
  episode loop plays (repro.algos.evaluate); or
- ``test(cfg, episodes, progress, description) -> rows``: an algorithm with its own episode driver (the MPC
  drives the CAVs by continuous commands) plays the test's ``episodes`` itself, rows as the loop's.

Capabilities: ``learns`` (a training loop; False: evaluation only, budgets do not apply, no model.pt),
``supervised`` (a run may train with the safety supervisor, ``tn``), ``deterministic`` (the result does not
depend on the run seed: one run per cell), ``benchmark`` (its row among the paper's MARL benchmarks of
Table III / Fig. 13-14, in the paper's order; None: not one), ``variants`` (standard / coded
implementations, DECISIONS.md §5), its ``label`` in tables and figures, ``colour`` (a seaborn palette index of
the authors' plot script, reference-code.md §7.8; None = the figure's own) and ``library`` (trained by
another library's loop, repro.interop; "" = ours).

Third-party algorithms add rows through the entry-point group ``repro.algorithms``: each entry point names an
:class:`Algorithm` (a worked example: ``examples/`` of the repository, docs/plugins.md).  They are loaded with
the table, on its first use; one that fails to load is reported in one line and left out, the other commands
unaffected.
"""

from __future__ import annotations

import functools
import importlib
import sys
from dataclasses import dataclass

ENTRY_POINT_GROUP = "repro.algorithms"


@dataclass(frozen=True)
class Algorithm:
    name: str
    label: str
    config: str  # "module:Class", the config dataclass
    train: str  # "module:function", train(cfg, run_dir, progress, stop_after)
    policy: str = ""  # "module:function", load_policy(model_path); "" = plays its own test episodes
    test: str = ""  # "module:function", test(cfg, episodes, progress, description) -> rows; "" = the shared loop
    learns: bool = True
    supervised: bool = False
    deterministic: bool = False
    benchmark: int | None = None  # the paper's MARL benchmarks' order (Table III rows); None: not one
    variants: bool = False
    colour: int | None = None
    library: str = ""

    def __post_init__(self):
        if bool(self.policy) == bool(self.test):
            raise ValueError(f"algorithm {self.name!r}: declare one of policy (played by the suite's episode loop) "
                             "or test (its own episode driver)")

    def config_class(self):
        return resolve(self.config)

    def train_entry(self):
        return resolve(self.train)

    def policy_entry(self):
        return resolve(self.policy) if self.policy else None

    def test_entry(self):
        return resolve(self.test) if self.test else None


def resolve(path: str):
    """The object an import path ``"module:name"`` names."""
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


BUILTIN = (
    Algorithm("ma2c", "MA2C", "repro.algos.config:TrainConfig", "repro.algos.ma2c:train",
              policy="repro.algos.ma2c:load_policy", supervised=True, colour=3),
    Algorithm("maa2c", "MAA2C", "repro.algos.config:MAA2CConfig", "repro.algos.maa2c:train",
              policy="repro.algos.maa2c:load_policy", benchmark=0, colour=0),
    Algorithm("mappo", "MAPPO", "repro.algos.config:MAPPOConfig", "repro.algos.mappo:train",
              policy="repro.algos.mappo:load_policy", benchmark=2, variants=True, colour=2),
    Algorithm("maacktr", "MAACKTR", "repro.algos.config:MAACKTRConfig", "repro.algos.maacktr:train",
              policy="repro.algos.maacktr:load_policy", benchmark=1, variants=True, colour=5),
    # evaluation only: nothing to train, its own episode driver; its prediction noise aside, the simulation is
    # deterministic: one evaluation per density
    Algorithm("mpc", "MPC", "repro.algos.config:MPCConfig", "repro.algos.mpc:train", test="repro.algos.mpc:play",
              learns=False, deterministic=True),
    # an independent library's MAPPO on our env (issue 30, docs/interop.md): trained with the interop extra,
    # tested (and drawn) like any other run without it
    Algorithm("benchmarl-mappo", "MAPPO (BenchMARL)", "repro.algos.config:BenchMARLMAPPOConfig",
              "repro.interop.benchmarl_mappo:train", policy="repro.interop.policy:load_policy", colour=4,
              library="benchmarl"),
)


@functools.cache
def _table() -> dict[str, Algorithm]:
    table = {a.name: a for a in BUILTIN}
    for row in _plugins(set(table)):
        table[row.name] = row
    return table


def _plugins(taken: set[str]) -> list[Algorithm]:
    """The rows of the installed ``repro.algorithms`` entry points; one that fails is reported and skipped."""
    from importlib.metadata import entry_points

    rows = []
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            row = ep.load()
            if not isinstance(row, Algorithm):
                raise TypeError(f"{ep.value} is a {type(row).__name__}, not a repro.algorithms.Algorithm")
            if row.name in taken:
                raise ValueError(f"its name {row.name!r} is taken")
        except Exception as e:  # a broken plugin must not break every command
            print(f"error: algorithm plugin {ep.name!r} ({ep.value}) not loaded: {type(e).__name__}: {e}",
                  file=sys.stderr)
            continue
        taken.add(row.name)
        rows.append(row)
    return rows


# The table and what the other layers derive from it, computed on use (a test may add a row to the table).
_DERIVED = {
    "TRAINED": lambda t: tuple(n for n, a in t.items() if a.learns),
    "TRAINED_HERE": lambda t: tuple(n for n, a in t.items() if a.learns and not a.library),  # repro.algos.trainer
    # the paper's MARL benchmarks in the paper's order
    "BENCHMARKS": lambda t: tuple(sorted((n for n, a in t.items() if a.benchmark is not None),
                                         key=lambda n: t[n].benchmark)),
    "WITH_VARIANTS": lambda t: tuple(n for n, a in t.items() if a.variants),
    "EVAL_ONLY": lambda t: frozenset(n for n, a in t.items() if not a.learns),
}


def __getattr__(name: str):
    if name == "ALGORITHMS":
        return _table()
    if name in _DERIVED:
        return _DERIVED[name](_table())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def configured_by(config: str) -> str:
    """The name of the built-in algorithm whose config dataclass is ``repro.algos.config:<config>``: a config class
    reads its ``algo`` from the table, which holds every algorithm name once."""
    path = f"repro.algos.config:{config}"
    (name,) = [a.name for a in BUILTIN if a.config == path]
    return name


def get(name: str) -> Algorithm:
    """The table entry of ``name`` (ValueError naming the choices otherwise)."""
    table = _table()
    try:
        return table[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown algo {name!r}; choose one of {', '.join(table)}") from None
