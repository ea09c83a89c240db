"""Our IQM, probability of improvement and stratified bootstrap against rliable 1.2.0's own functions, on the
committed Table III / tableS4 run scores (bs + T_n = 8 and the three MARL benchmarks, 10 seeds x 3 densities).

Needs the optional ``rliable`` extra (``tox -e rliable``): rliable 1.2.0 pins arch < 8, whose 7.x releases do
not import under pandas 3, so the extra installs arch 8 and rliable without its dependency pins (.ci/run); arch 8
renamed the bootstrap's ``random_state`` to ``seed``, which :func:`arch_random_state` maps back. rliable's
bootstrap draws from numpy's global generator (unseeded here: the comparison allows for bootstrap noise)."""

import numpy as np
import pytest

from repro import paths, stats
from repro.experiments import registry
from repro.experiments.results import find_runs
from repro.figures.aggregate import BETTER, METRICS, run_scores
from repro.runs import RunStatus

pytestmark = pytest.mark.rliable
rly = pytest.importorskip("rliable.library")
rmetrics = pytest.importorskip("rliable.metrics")

N_BOOT = 10_000
CI_TOL = {"collision_rate": 0.01, "avg_speed": 0.05, "return": 1.0}  # bootstrap noise at 10,000 resamples


@pytest.fixture(autouse=True)
def arch_random_state(monkeypatch):
    import arch.bootstrap as arch_bs

    for cls in (arch_bs.IIDBootstrap, arch_bs.IndependentSamplesBootstrap):
        init = cls.__init__

        def shim(self, *args, random_state=None, seed=None, _init=init, **kw):
            _init(self, *args, seed=random_state if seed is None else seed, **kw)

        monkeypatch.setattr(cls, "__init__", shim)


@pytest.fixture(scope="module")
def scores():
    art = registry.get("tableS4")
    found = find_runs(art, "full", paths.data_dir(), need=RunStatus.COMPLETE)
    modes = list(dict.fromkeys(g.mode for g in art.groups))
    methods = list(dict.fromkeys(g.label for g in art.groups))
    out = {}
    for metric in METRICS:
        for m in methods:  # runs x tasks, as rliable takes them; sign: higher is better
            cols = [BETTER[metric] * run_scores(found.records[(d, m)], metric) for d in modes]
            out[(metric, m)] = np.stack(cols, axis=1)
    return out, methods, art.reference


def test_iqm_and_its_ci_match_rliable(scores):
    table, methods, _ = scores
    for (metric, m), x in table.items():
        ours = stats.stratified_bootstrap("iqm", list(x.T), n_boot=N_BOOT)
        theirs = rmetrics.aggregate_iqm(x)
        assert ours[0] == pytest.approx(theirs, abs=1e-12), (metric, m)
        point, ci = rly.get_interval_estimates({m: x}, lambda s: np.array([rmetrics.aggregate_iqm(s)]), reps=N_BOOT)
        assert point[m][0] == pytest.approx(ours[0], abs=1e-12)
        assert ours[1] == pytest.approx(ci[m][0, 0], abs=CI_TOL[metric]), (metric, m, ours, ci[m])
        assert ours[2] == pytest.approx(ci[m][1, 0], abs=CI_TOL[metric]), (metric, m, ours, ci[m])


def test_probability_of_improvement_and_its_ci_match_rliable(scores):
    table, methods, ref = scores
    for metric in METRICS:
        x = table[(metric, ref)]
        for m in methods:
            if m == ref:
                continue
            y = table[(metric, m)]
            ours = stats.stratified_bootstrap("probability_of_improvement", list(x.T), list(y.T), n_boot=N_BOOT)
            assert ours[0] == pytest.approx(rmetrics.probability_of_improvement(x, y), abs=1e-12), (metric, m)
            pair = {f"{ref},{m}": (x, y)}
            point, ci = rly.get_interval_estimates(pair, rmetrics.probability_of_improvement, reps=N_BOOT)
            lo, hi = ci[f"{ref},{m}"].reshape(-1)
            assert ours[1] == pytest.approx(lo, abs=0.02) and ours[2] == pytest.approx(hi, abs=0.02), (metric, m)
