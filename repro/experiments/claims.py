"""The claims ledger: every claim of the paper's §V and conclusion that compares methods or names a value, as
data, scored from the run cache by the rules of DECISIONS.md §7 (fixed before the numbers were seen).

A :class:`Claim` quotes the paper, names its subsection, and is tested on one or more :class:`Part` s (one per
case: a density, a horizon, a pair of methods). A part's estimate is a weighted sum of per-method statistics
(``terms``: ``(artifact, mode, series, weight)``; ``A > B`` is ``A`` with weight 1 and ``B`` with -1):

- curve statistics (``final``: the last point of the seed's smoothed curve; ``auc``: the mean of the seed's
  curve over training, its area per epoch, for "converges faster"; ``mean``: the same on the training-speed
  curve, for "maintains higher training speed") and decision times (the runs' medians of the timing pass) are
  per-seed values: Welch's 95 % t-interval of the weighted sum;
- test metrics (``collision_rate``, ``avg_speed``, ``return``) are per-episode values of the high-power test set
  (``test_power.csv``, DECISIONS.md §2): the 95 % hierarchical bootstrap (seeds, then episodes) of the
  weighted sum; seeds that played identical episodes count once.

Tests: ``greater`` / ``less`` (the interval entirely above / below ``value``, 0 unless given: holds; entirely on
the other side: fails; else inconclusive), ``about`` (the interval inside ``value +- tol``: holds; disjoint:
fails), ``no_collisions`` (Clopper-Pearson 95 % bounds of the pooled power-set collision rate: upper < 0.005
holds, lower > 0.005 fails) and ``collides`` (its negation: lower > 0.005 holds, upper < 0.005 fails). A claim
over several cases holds when every part holds, fails when any fails, else is inconclusive. A claim the cache
cannot test is ``not testable`` with its reason; a part whose runs (or power tests) are not cached yet is
``not run yet``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from repro.experiments import registry
from repro.experiments.registry import BENCHMARK_LABELS, BENCHMARKS, T_N
from repro.metrics import TEST_METRICS
from repro.scenario import MODES
from repro.stats import (  # the verdict rules of DECISIONS.md §7
    FAILS,
    HOLDS,
    INCONCLUSIVE,
    NO_COLLISION_PRECISION,
    NOT_RUN,
    NOT_TESTABLE,
    combine,
    interval_verdict,
    rate_verdict,
)

VERDICTS = (HOLDS, FAILS, INCONCLUSIVE, NOT_TESTABLE, NOT_RUN)
CURVE_STATISTICS = ("final", "auc", "mean")
TEST_STATISTICS = TEST_METRICS  # a test statistic -> its test-episode column (repro.metrics)
TIMING_STATISTICS = ("decision_time_ms",)
COLUMNS = ["claim", "part", "section", "quote", "test", "statistic", "artifact", "density", "case", "ours", "ci_low",
           "ci_high", "target", "n_seeds", "n_episodes", "test_set", "verdict", "reason"]
OURS = "bs + T_n=8"  # the paper's proposed method (§V-D)


@dataclass(frozen=True)
class Part:
    case: str
    terms: tuple[tuple[str, str, str, float], ...]  # (artifact, mode, series, weight)
    value: float | None = None  # the claimed value of this part (else the claim's)

    @property
    def density(self) -> str:
        modes = {t[1] for t in self.terms}
        return modes.pop() if len(modes) == 1 else "several"


@dataclass(frozen=True)
class Claim:
    id: str
    section: str
    quote: str
    test: str  # greater | less | about | no_collisions | collides | not_testable
    statistic: str = ""
    parts: tuple[Part, ...] = ()
    value: float = 0.0
    tol: float = 0.0
    reason: str = ""  # why a claim is not testable; how a tolerance was read from the wording
    headline: bool = False  # one of the paper's main results: a line of the reproduction summary


def vs(artifact: str, mode: str, a: str, b: str | None = None, case: str | None = None,
       value: float | None = None) -> Part:
    """A part on ``a`` (minus ``b``) in one panel of an artifact."""
    terms = ((artifact, mode, a, 1.0),) + (((artifact, mode, b, -1.0),) if b else ())
    return Part(case or mode, terms, value)


def per_mode(artifact: str, a: str, b: str | None = None, modes=MODES) -> tuple[Part, ...]:
    return tuple(vs(artifact, m, a, b) for m in modes)


def _declare() -> tuple[Claim, ...]:
    tn8 = "bs + T_n=8"
    high_tn = (10, 12, 14)
    return (
        # --- §V-A reward design ---------------------------------------------------------------------------
        Claim("A1", "§V-A", "the proposed local reward outperforms the global reward design in terms of higher "
              "evaluation rewards ... across all three traffic scenarios", "greater", "final",
              per_mode("fig8", "bs (local reward)", "bs (global reward)"), headline=True),
        Claim("A2", "§V-A", "as well as faster convergence speed across all three traffic scenarios", "greater", "auc",
              per_mode("fig8", "bs (local reward)", "bs (global reward)")),
        Claim("A3", "§V-A", "it fails the control tasks in the Hard mode, with an evaluation reward less than 0",
              "less", "final", (vs("fig8", "hard", "bs (global reward)"),)),
        Claim("A4", "§V-A", "In the Easy and Medium modes, the global reward design performs well and achieves a "
              "reasonable reward", "not_testable", reason="names no value or comparison ('reasonable')"),
        Claim("T1a", "§V-A", "there are no collisions when a large enough w_c is selected (e.g., w_c >= 100)",
              "no_collisions", "collision_rate",
              tuple(vs("table1", "medium", f"w_c={w:g}", case=f"w_c={w:g}") for w in registry.W_C if w >= 100)),
        Claim("T1b", "§V-A", "the average traffic speed decreases as w_c further increases", "greater", "avg_speed",
              tuple(vs("table1", "medium", f"w_c={a:g}", f"w_c={b:g}", case=f"w_c={a:g} > w_c={b:g}")
                    for a, b in zip(registry.W_C[1:], registry.W_C[2:], strict=False))),
        Claim("T1c", "§V-A", "we set w_c to 200 since it represents a reasonable trade-off between safety margin and "
              "traffic efficiency", "not_testable", reason="a judgement, not a measurable statement"),
        # --- §V-B curriculum -------------------------------------------------------------------------------
        Claim("B1", "§V-B", "learning based on the trained model from easier tasks greatly expedites the speed of "
              "convergence", "greater", "auc", (vs("fig9", "hard", "bs + curriculum", "bs"),)),
        Claim("B2", "§V-B", "and improves the final model performance", "greater", "final",
              (vs("fig9", "hard", "bs + curriculum", "bs"),), headline=True),
        Claim("B3", "§V-B", "the curriculum learning strategy also improves the average vehicle speed up to 22 m/s "
              "compared to baseline method at 18 m/s", "about", "final",
              (vs("fig10", "hard", "bs + curriculum", "bs", case="hard: gain"),), value=4.0, tol=1.0,
              reason="one claim about the gain 22 - 18 = 4 m/s; each end printed to 1 m/s (+-0.5), so +-1"),
        # --- §V-C the safety supervisor -----------------------------------------------------------------------
        Claim("C1", "§V-C", "the proposed priority-based safety supervisor method has a better sample efficiency, "
              "evidenced by faster converge speed in all three traffic densities", "greater", "auc",
              per_mode("fig11", tn8, "bs"), reason="the supervisor at T_n = 8, the horizon the paper adopts"),
        Claim("C2", "§V-C", "the proposed priority-based safety supervisor method achieves higher evaluation reward "
              "even in the Hard traffic mode", "greater", "final", per_mode("fig11", tn8, "bs")),
        Claim("C3", "§V-C", "the algorithms with the safety supervisor maintain higher training speed than the "
              "baseline method", "greater", "mean",
              tuple(vs("fig12", m, f"bs + T_n={t}", "bs", case=f"{m}, T_n={t}") for m in MODES for t in T_N)),
        Claim("C4", "§V-C", "vehicle speeds are slower as the traffic density increases (26 m/s, 24 m/s and 22 m/s "
              "for Easy, Medium and Hard traffic densities, respectively)", "about", "final",
              tuple(vs("fig12", m, tn8, value=v) for m, v in zip(MODES, (26.0, 24.0, 22.0), strict=True)), tol=0.5,
              reason="training speed of bs + T_n = 8; printed to 1 m/s"),
        Claim("C5", "§V-C", "vehicle speeds are slower as the traffic density increases", "greater", "final",
              (Part("easy > medium", (("fig12", "easy", tn8, 1.0), ("fig12", "medium", tn8, -1.0))),
               Part("medium > hard", (("fig12", "medium", tn8, 1.0), ("fig12", "hard", tn8, -1.0))))),
        Claim("C6", "§V-C", "with the safety supervisor (T_n >= 7), the MARL can run without collisions in all "
              "traffic modes", "no_collisions", "collision_rate",
              tuple(vs("table2", m, f"bs + T_n={t}", case=f"{m}, T_n={t}") for m in MODES for t in T_N if t >= 7),
              headline=True),
        Claim("C7", "§V-C", "the baseline method has a collision rate of 0.07 and 0.16 for Medium and Hard traffic "
              "densities, respectively", "about", "collision_rate",
              (vs("table2", "medium", "bs", value=0.07), vs("table2", "hard", "bs", value=0.16)), tol=0.005),
        Claim("C8", "§V-C", "with only a short prediction horizon, e.g., T_n = 3 or 6, the MARL is still failed under "
              "challenging cases", "collides", "collision_rate",
              tuple(vs("table2", "hard", f"bs + T_n={t}", case=f"hard, T_n={t}") for t in (3, 6))),
        Claim("C9", "§V-C", "the agents still have 0.03 collision rate in the Hard traffic mode when choosing T_n = 6",
              "about", "collision_rate", (vs("table2", "hard", "bs + T_n=6"),), value=0.03, tol=0.005),
        Claim("C10", "§V-C", "if we further increase T_n (e.g., T_n = 10, 12, 14), the collision rate may increase",
              "greater", "collision_rate",
              tuple(vs("table2", m, f"bs + T_n={t}", tn8, case=f"{m}, T_n={t} vs 8") for m in MODES for t in high_tn),
              reason="against T_n = 8 ('further' from the reasonable 7, 8)"),
        Claim("C11", "§V-C", "Also, the average speed will decrease since the CAVs need to behave carefully to "
              "guarantee the safety in a large time horizon", "less", "avg_speed",
              tuple(vs("table2", m, f"bs + T_n={t}", tn8, case=f"{m}, T_n={t} vs 8") for m in MODES for t in high_tn)),
        Claim("C12", "§V-C", "In all traffic modes, safety supervisor always leads to higher average speed",
              "greater", "avg_speed", _supervised_vs_bs()),
        Claim("C13", "§V-C", "In all traffic modes, safety supervisor always leads to ... lower collision rate",
              "less", "collision_rate", _supervised_vs_bs()),
        Claim("C14", "§V-C", "the best average speed for the Easy traffic mode is achieved by baseline + T_n=8 "
              "(27.72 m/s) compared to the baseline method (23.52 m/s)", "greater", "avg_speed",
              tuple(vs("table2", "easy", tn8, other, case=f"easy, T_n=8 > {other}")
                    for other in ("bs",) + tuple(f"bs + T_n={t}" for t in T_N if t != 8))),
        Claim("C15", "§V-C", "As expected, the inference time increases as the prediction horizon increases",
              "greater", "decision_time_ms",
              tuple(vs("table2", m, f"bs + T_n={b}", f"bs + T_n={a}", case=f"{m}, T_n={b} > {a}")
                    for m in MODES for a, b in zip(T_N, T_N[1:], strict=False)),
              reason="median supervisor time per call of the timing pass, this machine"),
        Claim("C16", "§V-C", "it is expected that the algorithm can be implemented in real-time", "less",
              "decision_time_ms", tuple(vs("table2", m, tn8) for m in MODES), value=200.0,
              reason="real time = one decision (all CAVs, T_n = 8) within the 0.2 s control step, on this machine"),
        # the central claim, decided over 10 seeds x 500 power episodes (tableS6)
        Claim("C17", "§V-C", "most unsafe actions are replaced with safe ones by the safety supervisor: the supervisor "
              "lowers the collision rate (bs + T_n = 8 vs bs, 10 seeds)", "less", "collision_rate",
              per_mode("tableS6", tn8, "bs"), headline=True),
        Claim("C18", "§V-C", "the proposed safety supervisor ... leads to better traffic efficiency (test speed, "
              "bs + T_n = 8 vs bs, 10 seeds)", "greater", "avg_speed", per_mode("tableS6", tn8, "bs"), headline=True),
        Claim("C19", "§V-C", "achieves higher evaluation reward (test return, bs + T_n = 8 vs bs, 10 seeds)",
              "greater", "return", per_mode("tableS6", tn8, "bs"), headline=True),
        # --- §V-D benchmarks -------------------------------------------------------------------------------
        Claim("D1", "§V-D", "The proposed method (baseline + T_n=8) consistently outperforms the benchmarks in all "
              "traffic levels", "greater", "final", _ours_vs("fig13", BENCHMARKS), headline=True),
        Claim("D2", "§V-D", "The proposed method shows even greater advantage in terms of sample efficiency ... in the "
              "Hard mode over the benchmarks", "greater", "auc", _hard_gap_larger("auc"),
              reason="the gap to each benchmark in Hard minus the same gap in Easy and in Medium"),
        Claim("D3", "§V-D", "and training performance in the Hard mode over the benchmarks", "greater", "final",
              _hard_gap_larger("final"), reason="the gap to each benchmark in Hard minus the same gap in Easy "
              "and in Medium"),
        Claim("D4", "§V-D", "the proposed method has relatively higher average training speeds", "greater", "mean",
              _ours_vs("fig14", BENCHMARKS)),
        Claim("D5", "§V-D", "it is not wise to have high vehicle speed as in MAPPO methods in dense traffic, which "
              "will lead to very high collision rates", "greater", "collision_rate",
              (vs("table3", "hard", "MAPPO", OURS, case="hard: MAPPO vs bs + T_n=8"),)),
        Claim("D6", "§V-D", "high vehicle speed as in MAPPO methods in dense traffic", "greater", "avg_speed",
              (vs("table3", "hard", "MAPPO", OURS, case="hard: MAPPO vs bs + T_n=8"),)),
        Claim("D7", "§V-D", "The testing results also show that the proposed method can run without collisions",
              "no_collisions", "collision_rate", per_mode("table3", OURS), headline=True),
        Claim("D8", "§V-D", "and achieve higher efficiency than other benchmark algorithms", "greater", "avg_speed",
              _ours_vs("table3", ("mpc",) + BENCHMARKS), headline=True),
        Claim("D9", "§V-D", "the MPC can still lead to collisions (0.03, 0.03 and 0.40 collision rate in the Easy, "
              "Medium, and Hard traffic modes, respectively)", "about", "collision_rate",
              tuple(vs("table3", m, "MPC", value=v) for m, v in zip(MODES, (0.03, 0.03, 0.40), strict=True)),
              tol=0.005),
        Claim("D10", "§V-D", "the MPC can still lead to collisions", "collides", "collision_rate",
              per_mode("table3", "MPC")),
        Claim("D11", "§V-D", "when the number of vehicles grows, ... MPC finds it harder to obtain a collision-free "
              "policy", "greater", "collision_rate",
              (Part("medium > easy", (("table3", "medium", "MPC", 1.0), ("table3", "easy", "MPC", -1.0))),
               Part("hard > medium", (("table3", "hard", "MPC", 1.0), ("table3", "medium", "MPC", -1.0))))),
        Claim("D12", "§V-D", "This shows an advantage of model-free approaches that do not rely on explicit models",
              "less", "collision_rate", (vs("table3", "hard", OURS, "MPC", case="hard: bs + T_n=8 vs MPC"),)),
        Claim("D13", "§V-D", "In contrast, our RL-based approach requires much less computational capability",
              "not_testable", reason="the cache records the MPC's decision time per step only in its test's "
              "timing.json (a wall-clock mean during the test), not in a dedicated timing pass like Table II's"),
        # --- §V-E, §V-G ----------------------------------------------------------------------------------
        Claim("E1", "§V-E", "at the time step 25, vehicle 2 starts to slow down and makes space for vehicle 3 to merge",
              "not_testable", reason="describes one episode of the authors' policy (Fig. 15 draws one of ours)"),
        Claim("G1", "§V-G", "our approach can be easily extended to the multiple through-lane case and achieves good "
              "performance", "not_testable", reason="names no value or comparison ('good performance')"),
        Claim("G2", "§V-G", "we first tried to use the original reward design but ... the ego vehicles often "
              "conducting unnecessary and frequent lane changes", "not_testable",
              reason="no two-lane runs without the lane-change cost r_l are declared"),
        # --- §VI conclusion -------------------------------------------------------------------------------
        Claim("S1", "§VI", "the proposed approach consistently outperformed the benchmark approaches in terms of "
              "training efficiency", "greater", "auc", _ours_vs("fig13", BENCHMARKS)),
        Claim("S2", "§VI", "the proposed approach consistently outperformed the benchmark approaches in terms of ... "
              "collision rate", "less", "collision_rate", _ours_vs("table3", ("mpc",) + BENCHMARKS), headline=True),
        Claim("S3", "§VI", "A novel priority-based safety supervisor was also developed to enhance safety, improve "
              "learning efficiency, and increase traffic throughput", "greater", "auc",
              per_mode("fig11", tn8, "bs"), reason="learning efficiency: C1; safety: C17; throughput: C18"),
    )


def _supervised_vs_bs() -> tuple[Part, ...]:
    # T_n = 8 from the 10-seed study (tableS6), the other horizons from Table II's 3 seeds
    return tuple(vs("tableS6" if t == 8 else "table2", m, f"bs + T_n={t}", "bs", case=f"{m}, T_n={t}")
                 for m in MODES for t in T_N)


def _ours_vs(artifact: str, algos) -> tuple[Part, ...]:
    return tuple(vs(artifact, m, OURS, BENCHMARK_LABELS[a], case=f"{m}: vs {BENCHMARK_LABELS[a]}")
                 for m in MODES for a in algos)


def _hard_gap_larger(statistic: str) -> tuple[Part, ...]:
    out = []
    for a in BENCHMARKS:
        b = BENCHMARK_LABELS[a]
        for m in ("easy", "medium"):
            out.append(Part(f"gap to {b}: hard > {m}", (("fig13", "hard", OURS, 1.0), ("fig13", "hard", b, -1.0),
                                                        ("fig13", m, OURS, -1.0), ("fig13", m, b, 1.0))))
    return tuple(out)


CLAIMS: tuple[Claim, ...] = _declare()


# --- the data of a term -------------------------------------------------------------------------------
@dataclass
class Sample:
    """One method's data for a statistic: per-seed values (curves, timing) or per-seed episode arrays (test),
    from ``n_runs`` cached runs."""

    values: list = field(default_factory=list)
    n_runs: int = 0
    key: str = ""  # the runs and statistic: its bootstrap distribution's seed

    @property
    def n(self) -> int:
        return len(self.values)

    def boot(self, n_boot: int):
        """The two-level bootstrap distribution of the pooled mean, seeded by its runs and statistic: every claim
        and table cell on the same runs sees the same draws (:func:`repro.experiments.results.method_bootstrap`)."""
        from repro.experiments.results import method_bootstrap

        return method_bootstrap(self.key, self.values, n_boot)


class Data:
    """The cache as the ledger reads it: each artifact's runs found once, each method's sample built once."""

    def __init__(self, data_dir: Path, budget: str = "full"):
        self.data_dir, self.budget = Path(data_dir), budget
        self._found: dict = {}
        self._samples: dict = {}
        self._curves: dict = {}  # (run id, artifact metric) -> the run's raw curve (each training log read once)
        self._power: dict = {}  # run ids -> their distinct power-set episodes
        self._cache = None  # the data directory's index, read once

    def records(self, artifact: str, mode: str, series: str, curves: bool):
        from repro.experiments.cache import Cache
        from repro.experiments.results import find_runs
        from repro.runs import RunStatus

        key = (artifact, curves)
        if key not in self._found:
            self._cache = self._cache or Cache(self.data_dir)
            self._found[key] = find_runs(registry.get(artifact), self.budget, self.data_dir, allow_partial=True,
                                         running=False, need=RunStatus.TRAINED if curves else RunStatus.COMPLETE,
                                         cache=self._cache)
        return self._found[key].records.get((mode, series), [])

    def prefetch(self, claims) -> None:
        """Read every run file the claims' parts will read, on all cores (:func:`repro.runs.prefetch_run_files`)."""
        from repro.experiments.results import prefetch_curves
        from repro.runs import POWER_CSV, prefetch_run_files

        power, curves = [], {}
        for c in claims:
            if c.statistic in TIMING_STATISTICS:
                continue
            for p in c.parts:
                for artifact, mode, series, _ in p.terms:
                    recs = self.records(artifact, mode, series, c.statistic in CURVE_STATISTICS)
                    if c.statistic in CURVE_STATISTICS:
                        curves.setdefault(registry.get(artifact).metric, {}).update({r.run_id: r for r in recs})
                    else:
                        power += [(r, POWER_CSV) for r in recs]
        for metric, recs in curves.items():
            prefetch_curves(list(recs.values()), metric)
        prefetch_run_files(power)

    def sample(self, artifact: str, mode: str, series: str, statistic: str) -> Sample:
        """One method's sample, shared by every artifact that declares the same runs (Table III's bs + T_n = 8 is
        tableS6's)."""
        from repro.experiments.results import bootstrap_key

        curves = statistic in CURVE_STATISTICS
        recs = self.records(artifact, mode, series, curves)
        key = (tuple(r.run_id for r in recs), statistic, registry.get(artifact).metric if curves else "")
        if key not in self._samples:
            self._samples[key] = Sample(self._values(registry.get(artifact), recs, statistic), len(recs),
                                        bootstrap_key(statistic, key[0]))
        return self._samples[key]

    def curve(self, rec, metric: str):
        from repro.experiments.results import run_curve

        key = (rec.run_id, metric)
        if key not in self._curves:
            self._curves[key] = run_curve(rec, metric)[1]
        return self._curves[key]

    def _values(self, art, recs, statistic) -> list:
        if statistic in CURVE_STATISTICS:
            return curve_statistic([self.curve(r, art.metric) for r in recs], statistic)
        if statistic in TIMING_STATISTICS:
            from repro.runs import read_timing

            vals = [(read_timing(r.path).get("decision_time") or {}).get("supervisor_ms_median") for r in recs]
            return [v for v in vals if v is not None]
        frames = self.power_tests(recs)
        if frames is None:
            return []  # a power test not run yet: the part waits for it
        col = TEST_STATISTICS[statistic]
        return [f[col].to_numpy(dtype=float) for f in frames]

    def power_tests(self, recs):
        """The power-set episodes of the runs ``recs`` that played distinct episodes, read once for every statistic
        (None when a run has no power test yet)."""
        from repro.experiments.results import distinct_seed_tests

        key = tuple(r.run_id for r in recs)
        if key not in self._power:
            frames = [r.power_episodes() for r in recs]
            self._power[key] = None if any(f is None for f in frames) else distinct_seed_tests(frames)
        return self._power[key]


@cache
def _declared(artifact: str) -> dict:
    from repro.experiments.results import declared_seeds

    return declared_seeds(registry.get(artifact))


def curve_statistic(curves, statistic: str) -> list[float]:
    """Per seed: the last point of the smoothed curve (``final``) or the curve's mean over training (``auc`` of
    an evaluation curve, ``mean`` of a training-speed curve), on the epochs every seed has."""
    import numpy as np

    from repro.experiments.results import SMOOTH_WINDOW
    from repro.stats import trailing_mean

    curves = [c for c in curves if len(c)]
    if not curves:
        return []
    n = min(len(c) for c in curves)
    if statistic == "final":
        return [float(trailing_mean(c[:n], SMOOTH_WINDOW)[-1]) for c in curves]
    return [float(np.mean(c[:n])) for c in curves]


# --- scoring ------------------------------------------------------------------------------------------
def score_part(claim: Claim, part: Part, data: Data, n_boot: int = 10_000) -> dict:
    """One ledger row: the part's estimate, its 95 % interval and the verdict."""
    from repro.stats import percentile_interval, welch_contrast_ci

    value = claim.value if part.value is None else part.value
    samples = [data.sample(a, m, s, claim.statistic) for a, m, s, _ in part.terms]
    declared = [_declared(a).get((m, s), 0) for a, m, s, _ in part.terms]
    weights = [w for *_, w in part.terms]
    row = {"n_seeds": "/".join(str(s.n) for s in samples),
           "n_episodes": "/".join(str(sum(len(v) for v in s.values)) if claim.statistic in TEST_STATISTICS else "-"
                                  for s in samples),
           "test_set": "power" if claim.statistic in TEST_STATISTICS else
           "timing pass" if claim.statistic in TIMING_STATISTICS else "training curves"}
    if any(s.n == 0 or s.n_runs < d for s, d in zip(samples, declared, strict=True)):
        short = ", ".join(f"{s.n_runs} of {d} runs" for s, d in zip(samples, declared, strict=True) if s.n_runs < d)
        return {**row, "ours": math.nan, "ci_low": math.nan, "ci_high": math.nan, "target": _target(claim, value),
                "verdict": NOT_RUN, "reason": f"not cached yet: {short or 'power test'}"}
    if claim.test in ("no_collisions", "collides"):
        (sample,) = samples
        events = int(sum(v.sum() for v in sample.values))
        n = int(sum(v.size for v in sample.values))
        verdict, lo, hi = rate_verdict(claim.test, events, n)
        return {**row, "ours": events / n, "ci_low": lo, "ci_high": hi, "target": _target(claim, value),
                "verdict": verdict, "reason": f"{events} of {n} episodes crashed (Clopper-Pearson 95 %)"}
    if claim.statistic in TEST_STATISTICS:
        import numpy as np

        est = float(sum(w * np.concatenate(s.values).mean() for s, w in zip(samples, weights, strict=True)))
        lo, hi = percentile_interval(sum(w * s.boot(n_boot) for s, w in zip(samples, weights, strict=True)))
    else:
        est, lo, hi = welch_contrast_ci([s.values for s in samples], weights)
    reason = "" if not math.isnan(lo) else "one seed per method: no seed-to-seed spread to estimate"
    return {**row, "ours": est, "ci_low": lo, "ci_high": hi, "target": _target(claim, value),
            "verdict": interval_verdict(claim.test, lo, hi, value, claim.tol), "reason": reason}


def _target(claim: Claim, value: float) -> str:
    if claim.test == "greater":
        return f"> {value:g}"
    if claim.test == "less":
        return f"< {value:g}"
    if claim.test == "about":
        return f"{value:g} ± {claim.tol:g}"
    return f"rate {'<' if claim.test == 'no_collisions' else '>'} {NO_COLLISION_PRECISION:g}"


def ledger_frame(data_dir: Path, budget: str = "full", claims=CLAIMS, n_boot: int = 10_000):
    """One row per claim part and one ``whole`` row per claim of several parts (:data:`COLUMNS`)."""
    import pandas as pd

    data = Data(data_dir, budget)
    data.prefetch(claims)
    rows = []
    for c in claims:
        base = {"claim": c.id, "section": c.section, "quote": c.quote, "test": c.test, "statistic": c.statistic}
        if c.test == "not_testable":
            rows.append({**base, "part": "whole", "artifact": "", "density": "", "case": "", "ours": math.nan,
                         "ci_low": math.nan, "ci_high": math.nan, "target": "", "n_seeds": "", "n_episodes": "",
                         "test_set": "", "verdict": NOT_TESTABLE, "reason": c.reason})
            continue
        parts = []
        for i, p in enumerate(c.parts, 1):
            r = score_part(c, p, data, n_boot)
            r["reason"] = "; ".join(x for x in (r["reason"], c.reason) if x)
            parts.append({**base, "part": str(i), "artifact": ",".join(dict.fromkeys(t[0] for t in p.terms)),
                          "density": p.density, "case": p.case, **r})
        rows += parts
        if len(parts) > 1:
            verdict = combine(r["verdict"] for r in parts)
            counts = {v: sum(r["verdict"] == v for r in parts) for v in VERDICTS}
            rows.append({**base, "part": "whole", "artifact": parts[0]["artifact"], "density": "all",
                         "case": f"{len(parts)} cases", "ours": math.nan, "ci_low": math.nan, "ci_high": math.nan,
                         "target": "every case", "n_seeds": "", "n_episodes": "", "test_set": parts[0]["test_set"],
                         "verdict": verdict,
                         "reason": ", ".join(f"{k} {v}" for v, k in counts.items() if k)})
    return pd.DataFrame(rows, columns=COLUMNS)


def claim_verdicts(frame) -> dict[str, str]:
    """claim id -> its verdict (the whole row of a claim of several parts, else its one part)."""
    out = {}
    for cid, g in frame.groupby("claim", sort=False):
        whole = g[g["part"] == "whole"]
        out[cid] = (whole if len(whole) else g)["verdict"].iloc[0]
    return out


def summary_counts(frame) -> dict[str, int]:
    verdicts = list(claim_verdicts(frame).values())
    return {v: verdicts.count(v) for v in VERDICTS}


def summary_line(frame) -> str:
    c = summary_counts(frame)
    line = (f"claims: {c[HOLDS]} hold, {c[FAILS]} fail, {c[INCONCLUSIVE]} inconclusive, "
            f"{c[NOT_TESTABLE]} not testable")
    return line + (f", {c[NOT_RUN]} not run yet" if c[NOT_RUN] else "")


def write(frame, out: Path) -> list[Path]:
    """paper_figures/claims.csv (floats to 6 digits, as the other artifacts' CSVs)."""
    from repro.runs import atomic_write_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "claims.csv"
    atomic_write_text(path, frame.to_csv(index=False, float_format="%.6f", lineterminator="\n"))
    return [path]
