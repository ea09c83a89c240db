"""Every artifact of the paper's §V, declared as data: which runs it needs and how it is drawn.

One ``Artifact`` per figure or table. Its ``groups`` are (mode, label) cells, each holding one
``RunSpec`` per seed: for a figure a mode is a panel and a label a curve, for a table a mode is a block of
rows and a label a column. Specs are declared at the full budget; ``runs_for(..., budget)`` rescales them.
Equal specs in different artifacts are the same run, so e.g. the Medium local-reward run of Fig. 8 is also
Table I's w_c = 200 column and the curriculum parent of Fig. 9's Hard run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

from repro import algorithms
from repro.algos.config import TrainConfig, config_class
from repro.experiments.errors import NotBuildableError, UnknownArtifactError
from repro.experiments.specs import SEEDS, Budget, RunSpec, topological
from repro.scenario import MODES

W_C = (10.0, 100.0, 200.0, 1000.0, 10000.0)  # Table I
T_N = (3, 6, 7, 8, 9, 10, 12, 14)  # Table II
# the MARL benchmarks (repro.algorithms) in the paper's row order of Table III / Fig. 13-14
BENCHMARKS = algorithms.BENCHMARKS
# Table III's methods (and Fig. 13-14's curves) over 10 seeds: the paper's 3, then 7 more (DECISIONS.md §2,
# "aggregate comparisons over 10 seeds"); the MPC is deterministic: one evaluation per density (seed 0)
HEADLINE_SEEDS = SEEDS + (1, 2, 3, 4, 5, 6, 7)
# the benchmarks with two implementations (DECISIONS.md §5, revised), in the supplement's row order
VARIANT_BENCHMARKS = algorithms.WITH_VARIANTS
BENCHMARK_LABELS = {name: a.label for name, a in algorithms.ALGORITHMS.items()}
# seaborn palette indices of the authors' plot script (reference-code.md §7.8); "ours" = MA2C's
PALETTE = {name: a.colour for name, a in algorithms.ALGORITHMS.items() if a.colour is not None} | \
    {"ours": algorithms.get(TrainConfig.ALGO).colour}
# y limits of the authors' benchmark plot (evaluation reward); used as a floor, widened to fit our data
# the artifacts whose runs the claims ledger reads (repro.experiments.claims; a test keeps the two in step)
CLAIM_ARTIFACTS = ("fig8", "table1", "fig9", "fig11", "table2", "fig13", "table3", "tableS6")
PAPER_YLIM = {"easy": (10.0, 80.0), "medium": (-50.0, 75.0), "hard": (-50.0, 65.0)}



@dataclass(frozen=True)
class Group:
    mode: str
    label: str
    specs: tuple[RunSpec, ...]
    color: int | None = None  # seaborn "deep" palette index
    dashed: bool = False


@dataclass(frozen=True)
class Artifact:
    id: str
    kind: str  # "figure" | "table"
    title: str
    paper: str  # where in the paper
    source: str  # "runs" | "analytic" | "not_buildable"
    metric: str = ""  # eval_return | train_speed | test | policy | merging_cost | aggregate
    groups: tuple[Group, ...] = ()
    panels: tuple[str, ...] = MODES
    reason: str = ""  # why it is not buildable
    ylim: dict = field(default_factory=dict)  # mode -> (lo, hi) floor of the y range
    reference: str = ""  # metric "aggregate": the label whose probability of improvement over the others is given
    power: bool = False  # its runs also play the high-power test set (DECISIONS.md §2): claims are decided on it
    test_set: str = "paper"  # a table's cells: the paper's 30 test episodes, or "power" (the high-power set)

    def specs(self) -> tuple[RunSpec, ...]:
        return tuple(s for g in self.groups for s in g.specs)

    @property
    def algos(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(s.config.algo for s in topological(self.specs())))


# --- spec builders ------------------------------------------------------------------------------
# cached: artifacts share runs, so a declaration repeated across them is the same spec, built once
@cache
def bs(mode: str, seed: int, *, reward: str = "local", w_c: float = 200.0, tn: int | None = None,
       curriculum: bool = False, stored_action: str = "proposed", lanes: int = 1,
       supervisor_mode: str = "paper") -> RunSpec:
    """The paper's baseline MA2C (+ supervisor T_n); Hard with curriculum starts from the same Medium run.
    ``stored_action`` (DECISIONS.md §3), ``lanes`` (the multiple through-lane scenario, §V-G) and
    ``supervisor_mode`` (the authors' supervisor "legacy", docs/supervisor.md) are TrainConfig fields like the
    others."""
    parent = bs("medium", seed, reward=reward, w_c=w_c, tn=tn, stored_action=stored_action, lanes=lanes,
                supervisor_mode=supervisor_mode) if curriculum and mode == "hard" else None
    # without a supervisor both learning rules are one and no supervisor mode acts: the config keeps its defaults
    supervised = {"stored_action": stored_action, "supervisor_mode": supervisor_mode} if tn is not None else {}
    return RunSpec(TrainConfig(mode=mode, seed=seed, reward=reward, w_c=float(w_c), tn=tn, lanes=lanes, **supervised),
                   parent)


@cache
def benchmark(algo: str, mode: str, seed: int, variant: str = "standard") -> RunSpec:
    """A MARL benchmark run (DECISIONS.md §5: global reward, no supervisor, from scratch); MAPPO and MAACKTR
    have a ``variant`` (DECISIONS.md §5, revised), the other algorithms none."""
    variants = {"variant": variant} if algo in VARIANT_BENCHMARKS else {}
    return RunSpec(config_class(algo)(mode=mode, seed=seed, reward="global", **variants))


def seeds(builder, seed_list: tuple[int, ...] = SEEDS, **kw) -> tuple[RunSpec, ...]:
    return tuple(builder(seed=s, **kw) for s in seed_list)


def _fig8_groups():
    for m in MODES:
        yield Group(m, "bs (local reward)", seeds(bs, mode=m), color=PALETTE["ours"])
        yield Group(m, "bs (global reward)", seeds(bs, mode=m, reward="global"), color=0, dashed=True)


def _curriculum_groups():
    yield Group("hard", "bs", seeds(bs, mode="hard"), color=0, dashed=True)
    yield Group("hard", "bs + curriculum", seeds(bs, mode="hard", curriculum=True), color=PALETTE["ours"])


_TN_COLORS = (0, 1, 2, 3, 4, 5, 6, 8, 9)  # 7 (grey) is the baseline's


def _supervisor_groups():
    for m in MODES:
        yield Group(m, "bs", seeds(bs, mode=m, curriculum=True), color=7, dashed=True)
        for tn, c in zip(T_N, _TN_COLORS, strict=False):
            yield Group(m, f"bs + T_n={tn}", seeds(bs, mode=m, tn=tn, curriculum=True), color=c)


def _legacy_groups():
    # Supplementary: Table II as coded, the authors' supervisor (reference-code.md §6) at every horizon, beside
    # the same baseline; same labels as Table II, so its cells sit beside the paper's and ours
    for m in MODES:
        yield Group(m, "bs", seeds(bs, mode=m, curriculum=True), color=7, dashed=True)
        for tn, c in zip(T_N, _TN_COLORS, strict=False):
            yield Group(m, f"bs + T_n={tn}", seeds(bs, mode=m, tn=tn, curriculum=True, supervisor_mode="legacy"),
                        color=c)


def _stored_action_groups():
    # Supplementary: which action the supervised learner stores (docs/deviations.md, "Known problem")
    for m in MODES:
        yield Group(m, "bs + T_n=8, executed a' stored (Alg. 2 as written)",
                    seeds(bs, mode=m, tn=8, curriculum=True, stored_action="executed"), color=0, dashed=True)
        yield Group(m, "bs + T_n=8, proposed a stored", seeds(bs, mode=m, tn=8, curriculum=True),
                    color=PALETTE["ours"])


def _multilane_groups():
    # Fig. 16 (§V-G): the supervisor on two through lanes, bs and bs + T_n = 8 (the paper's comparison
    # horizon), Hard from Medium (curriculum, as every Hard run of the proposed method)
    for m in MODES:
        yield Group(m, "bs", seeds(bs, mode=m, curriculum=True, lanes=2), color=7, dashed=True)
        yield Group(m, "bs + T_n=8", seeds(bs, mode=m, tn=8, curriculum=True, lanes=2), color=PALETTE["ours"])


def _benchmark_groups(algos):
    # Table III / Fig. 13-14: the standard variants, 10 seeds (the MPC: one evaluation per density)
    for m in MODES:
        for a in algos:
            seed_list = SEEDS[:1] if algorithms.get(a).deterministic else HEADLINE_SEEDS
            yield Group(m, BENCHMARK_LABELS[a], seeds(benchmark, seed_list, algo=a, mode=m), color=PALETTE.get(a, 7),
                        dashed=True)
        yield Group(m, "bs + T_n=8", seeds(bs, HEADLINE_SEEDS, mode=m, tn=8, curriculum=True), color=PALETTE["ours"])


def _supervisor_effect_groups():
    # Supplementary: the paper's central comparison, the baseline with and without the supervisor, over the 10
    # seeds Table III's methods have (DECISIONS.md §2: decided on the high-power test set); Hard from Medium
    for m in MODES:
        yield Group(m, "bs", seeds(bs, HEADLINE_SEEDS, mode=m, curriculum=True), color=7, dashed=True)
        yield Group(m, "bs + T_n=8", seeds(bs, HEADLINE_SEEDS, mode=m, tn=8, curriculum=True), color=PALETTE["ours"])


def _variant_groups():
    # Supplementary: MAPPO and MAACKTR as the authors code them beside the standard algorithms (3 seeds)
    for m in MODES:
        for a in VARIANT_BENCHMARKS:
            for variant in ("coded", "standard"):
                yield Group(m, f"{BENCHMARK_LABELS[a]} ({variant})", seeds(benchmark, algo=a, mode=m, variant=variant),
                            color=PALETTE[a], dashed=variant == "coded")


def _interop_groups():
    # Supplementary (issue 30, docs/interop.md): an independent library's MAPPO (BenchMARL's, its own defaults)
    # beside our standard MAPPO, the paper's 3 seeds (the same runs as Table III's first three)
    for m in MODES:
        yield Group(m, BENCHMARK_LABELS["mappo"], seeds(benchmark, algo="mappo", mode=m), color=PALETTE["mappo"],
                    dashed=True)
        yield Group(m, BENCHMARK_LABELS["benchmarl-mappo"], seeds(benchmark, algo="benchmarl-mappo", mode=m),
                    color=PALETTE["benchmarl-mappo"])


def _leaderboard_groups():
    # every algorithm of the table (repro.algorithms, a plugin's included) under the paper's protocol, one column
    # each: the paper's method as Table III has it (bs + T_n=8, Hard from Medium), every other algorithm at its
    # config's defaults with the benchmarks' global reward (their standard variants), 10 seeds (one if its row is
    # deterministic); the same runs as Table III's where it has them
    for m in MODES:
        for a, row in algorithms.ALGORITHMS.items():
            if row.supervised:
                yield Group(m, "bs + T_n=8", seeds(bs, HEADLINE_SEEDS, mode=m, tn=8, curriculum=True),
                            color=PALETTE.get(a, 7))
            else:
                seed_list = SEEDS[:1] if row.deterministic else HEADLINE_SEEDS
                yield Group(m, BENCHMARK_LABELS[a], seeds(benchmark, seed_list, algo=a, mode=m),
                            color=PALETTE.get(a, 7), dashed=True)


def _declare() -> dict[str, Artifact]:
    fig8 = tuple(_fig8_groups())
    cur = tuple(_curriculum_groups())
    sup = tuple(_supervisor_groups())
    bench = tuple(_benchmark_groups(BENCHMARKS))
    store = tuple(_stored_action_groups())
    arts = [
        # the scene figures (repro.figures.scenes): a real Hard scene, a real supervisor decision, the settings
        Artifact("fig1", "figure", "The on-ramp merge scenario: a Hard scene of a test episode (bs + curriculum)",
                 "Fig. 1, §I", "runs", metric="scene", panels=("hard",),
                 groups=(Group("hard", "bs + curriculum", (bs("hard", SEEDS[0], curriculum=True),)),)),
        Artifact("fig5", "figure", "Trajectory conflict: a supervisor replacement of a test episode (Hard, T_n=8)",
                 "Fig. 5, §IV-B", "runs", metric="conflict", panels=("hard",),
                 groups=(Group("hard", "bs + T_n=8", (bs("hard", SEEDS[0], tn=8, curriculum=True),)),)),
        Artifact("fig7", "figure", "Scenario settings: spawn points, segments and vehicle counts", "Fig. 7, §V",
                 "analytic", metric="scenario_settings", panels=()),
        Artifact("fig3", "figure", "Merging cost r_m over the merge section", "Fig. 3, §III-A", "analytic",
                 metric="merging_cost", panels=()),
        # the drawn figures, from the code (repro.figures.schematics, repro.figures.scenes): the system with a run's
        # settings, the network built from its class, the supervisor's safety margins on a real decision
        Artifact("fig2", "figure", "System and simulation setup, labelled from a run's config (Hard, T_n=8)",
                 "Fig. 2, §III-A, §IV", "runs", metric="system", panels=("hard",),
                 groups=(Group("hard", "bs + T_n=8", (bs("hard", SEEDS[0], tn=8, curriculum=True),)),)),
        Artifact("fig4", "figure", "Network architecture read from ActorCritic (N = 5 and N = 8), with action masking",
                 "Fig. 4, §III-C", "analytic", metric="network", panels=()),
        Artifact("fig6", "figure", "Safety margins, turning left vs keeping straight: a test decision (Hard, T_n=8)",
                 "Fig. 6, §IV-B", "runs", metric="margins", panels=("hard",),
                 groups=(Group("hard", "bs + T_n=8", (bs("hard", SEEDS[0], tn=8, curriculum=True),)),)),
        Artifact("fig8", "figure", "Evaluation reward: local vs global reward", "Fig. 8, §V-A", "runs",
                 metric="eval_return", groups=fig8),
        Artifact("table1", "table", "Effect of w_c (Medium)", "Table I, §V-A", "runs", metric="test",
                 groups=tuple(Group("medium", f"w_c={w:g}", seeds(bs, mode="medium", w_c=w)) for w in W_C),
                 panels=("medium",), power=True),
        Artifact("fig9", "figure", "Evaluation reward with and without curriculum (Hard)", "Fig. 9, §V-B",
                 "runs", metric="eval_return", groups=cur, panels=("hard",)),
        Artifact("fig10", "figure", "Average training speed with and without curriculum (Hard)",
                 "Fig. 10, §V-B", "runs", metric="train_speed", groups=cur, panels=("hard",)),
        Artifact("fig11", "figure", "Evaluation reward with the n-step safety supervisor", "Fig. 11, §V-C",
                 "runs", metric="eval_return", groups=sup, power=True),
        Artifact("fig12", "figure", "Average training speed with the n-step safety supervisor",
                 "Fig. 12, §V-C", "runs", metric="train_speed", groups=sup, power=True),
        Artifact("table2", "table", "n-step safety supervisor on the baseline", "Table II, §V-C", "runs",
                 metric="test", groups=sup, power=True),
        Artifact("fig13", "figure", "Evaluation reward: bs + T_n=8 vs MARL benchmarks", "Fig. 13, §V-D",
                 "runs", metric="eval_return", groups=bench, ylim=dict(PAPER_YLIM), power=True),
        Artifact("fig14", "figure", "Average training speed: bs + T_n=8 vs MARL benchmarks", "Fig. 14, §V-D",
                 "runs", metric="train_speed", groups=bench, power=True),
        Artifact("table3", "table", "bs + T_n=8 vs benchmarks", "Table III, §V-D", "runs", metric="test",
                 groups=tuple(_benchmark_groups(("mpc",) + BENCHMARKS)), power=True),
        Artifact("fig15", "figure", "Learned policy: snapshots at steps 25, 37, 50 and CAV speeds (Hard)",
                 "Fig. 15, §V-E", "runs", metric="policy", panels=("hard",),
                 groups=(Group("hard", "bs + T_n=8", (bs("hard", SEEDS[0], tn=8, curriculum=True),)),)),
        Artifact("figS1", "figure", "Evaluation reward: supervised bs learning from a' vs a (ours)",
                 "supplementary (Alg. 2 vs the authors' code)", "runs", metric="eval_return", groups=store),
        Artifact("tableS1", "table", "Supervised bs (T_n=8) learning from a' vs a (ours)",
                 "supplementary (Alg. 2 vs the authors' code)", "runs", metric="test", groups=store),
        Artifact("tableS2", "table", "Table II as coded: the authors' supervisor (legacy mode) on the baseline",
                 "supplementary (Table II, the authors' supervisor)", "runs", metric="test",
                 groups=tuple(_legacy_groups())),
        Artifact("fig16", "figure", "Evaluation reward with the n-step safety supervisor, multiple through lanes",
                 "Fig. 16, §V-G", "runs", metric="eval_return", groups=tuple(_multilane_groups()), power=True),
        Artifact("tableS3", "table", "MAPPO and MAACKTR: the authors' code vs the standard algorithms",
                 "supplementary (§V-D benchmark variants)", "runs", metric="test", groups=tuple(_variant_groups())),
        Artifact("tableS4", "table", "bs + T_n=8 vs benchmarks over 10 seeds: IQM and probability of improvement",
                 "supplementary (§V-D aggregate statistics)", "runs", metric="aggregate", groups=bench,
                 reference="bs + T_n=8", power=True),
        Artifact("figS4", "figure", "bs + T_n=8 vs benchmarks over 10 seeds: IQM and probability of improvement",
                 "supplementary (§V-D aggregate statistics)", "runs", metric="aggregate", groups=bench,
                 reference="bs + T_n=8", power=True),
        Artifact("tableS5", "table", "Our MAPPO vs BenchMARL's MAPPO: IQM and probability of improvement",
                 "supplementary (§V-D, an independent MAPPO)", "runs", metric="aggregate",
                 groups=tuple(_interop_groups()), reference=BENCHMARK_LABELS["benchmarl-mappo"]),
        Artifact("figS5", "figure", "Evaluation reward: our MAPPO vs BenchMARL's MAPPO",
                 "supplementary (§V-D, an independent MAPPO)", "runs", metric="eval_return",
                 groups=tuple(_interop_groups()), ylim=dict(PAPER_YLIM)),
        Artifact("tableS6", "table", "The supervisor's effect over 10 seeds: bs vs bs + T_n=8 (high-power test set)",
                 "supplementary (§V-C central claim, DECISIONS.md §2)", "runs", metric="test",
                 groups=tuple(_supervisor_effect_groups()), power=True, test_set="power"),
        # its rows follow the algorithm table: a plugin's row (repro.algorithms) is swept and tabulated here, and
        # any other algorithm's tested runs of the cache are listed after them (repro.experiments.leaderboard)
        Artifact("leaderboard", "table", "Leaderboard: every algorithm under the paper's protocol beside bs + T_n=8",
                 "issue 29 (the paper's methods beside any other algorithm)", "runs", metric="leaderboard",
                 groups=tuple(_leaderboard_groups()), reference="bs + T_n=8"),
    ]
    by_id = {a.id: a for a in arts}
    # the claims ledger (repro.experiments.claims): every run a claim reads, its groups under their artifact's id
    by_id["claims"] = Artifact("claims", "table", "The paper's claims scored (DECISIONS.md §7)", "§V and §VI", "runs",
                               metric="claims", groups=tuple(Group(g.mode, f"{aid}: {g.label}", g.specs)
                                                             for aid in CLAIM_ARTIFACTS for g in by_id[aid].groups))
    return by_id


ARTIFACTS: dict[str, Artifact] = _declare()
_BY_LOWER = {k.lower(): k for k in ARTIFACTS}  # ids are looked up case-insensitively


def get(artifact_id: str | int, kind: str = "figure") -> Artifact:
    """``get("fig8")``, ``get(8)`` or ``get("8")`` (a figure), ``get(1, "table")``."""
    if isinstance(artifact_id, str) and artifact_id.strip().isdigit():
        artifact_id = int(artifact_id)
    key = f"{'fig' if kind == 'figure' else 'table'}{artifact_id}" if isinstance(artifact_id, int) \
        else str(artifact_id).strip()
    found = _BY_LOWER.get(key.lower())
    if found is None:
        raise UnknownArtifactError(f"unknown artifact {key!r}; known: {', '.join(ARTIFACTS)}")
    return ARTIFACTS[found]


def check_buildable(artifact: Artifact) -> None:
    """Raise a one-line ``NotBuildableError`` unless every run of the artifact can be made."""
    if artifact.source == "not_buildable":
        raise NotBuildableError(f"{artifact.id} is not buildable yet: {artifact.reason}")


def resolve(artifact_ids) -> tuple[list[Artifact], list[tuple[Artifact, str]]]:
    """(buildable artifacts, [(skipped artifact, reason)]). ``"all"`` skips what cannot be built; naming
    an unbuildable artifact explicitly raises."""
    if artifact_ids == "all" or artifact_ids == ["all"]:
        ok, skipped = [], []
        for a in ARTIFACTS.values():
            if a.source == "analytic":
                continue
            try:
                check_buildable(a)
                ok.append(a)
            except NotBuildableError as e:
                skipped.append((a, str(e)))
        return ok, skipped
    if isinstance(artifact_ids, str):
        artifact_ids = [artifact_ids]
    arts = [get(i) for i in artifact_ids]
    for a in arts:
        check_buildable(a)
    return arts, []


def runs_for(artifact_ids, budget: str | Budget = "full") -> list[RunSpec]:
    """The unique runs (curriculum parents included) the artifacts need, parents first."""
    arts, _ = resolve(artifact_ids)
    return topological(s.with_budget(budget) for a in arts for s in a.specs())


def declared_runs() -> list[RunSpec]:
    """Every run an artifact declares, buildable yet or not (curriculum parents included, parents first), at the
    full budget it is declared at: the runs the cache is for (``repro cache orphans`` lists the others)."""
    return topological(s for a in ARTIFACTS.values() for s in a.specs())


def _spec_budget(spec: RunSpec) -> Budget:
    return Budget("spec", spec.config.episodes, spec.config.eval_every, spec.config.eval_episodes)


@cache
def _runs_of(kind: str, algo: str, budget: Budget) -> frozenset[RunSpec]:
    """The ``algo`` runs (at ``budget``: an MPC spec's fits no other algorithm) of the artifacts with ``power``
    or of the policy figures."""
    uses = {"power": lambda a: a.power, "policy": lambda a: a.metric == "policy"}[kind]
    return frozenset(s.with_budget(budget) for a in ARTIFACTS.values() if uses(a) for s in a.specs()
                     if s.config.algo == algo)


def needs_power_test(spec: RunSpec) -> bool:
    """Whether an artifact with ``power`` (a table or claim decided on the high-power test set) uses this run, at
    whatever budget it was scaled to."""
    return spec in _runs_of("power", spec.config.algo, _spec_budget(spec))


def needs_policy_episode(spec: RunSpec) -> bool:
    """Whether a policy figure (Fig. 15) draws this run, at whatever budget it was scaled to."""
    return spec in _runs_of("policy", spec.config.algo, _spec_budget(spec))
