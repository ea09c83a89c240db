"""The claims ledger: DECISIONS.md §7 verdicts from cached numbers (fake caches, hand-set power-set episodes)."""

import pandas as pd
import pytest

from repro import runs
from repro.experiments import claims, registry
from repro.experiments.cache import Cache
from repro.experiments.claims import Claim, vs
from repro.stats import FAILS, HOLDS, INCONCLUSIVE, NOT_RUN, NOT_TESTABLE

from helpers.fake_trainer import fake_cache

SPEED_CLAIM = Claim("X1", "§V-A", "speed decreases as w_c increases", "greater", "avg_speed",
                    (vs("table1", "medium", "w_c=100", "w_c=200"),))


@pytest.fixture
def cache(tmp_path):
    fake_cache(tmp_path, ["table1"], budget="smoke")
    return tmp_path


def power_file(cache, label: str):
    spec = next(g for g in registry.get("table1").groups if g.label == label).specs
    return [Cache(cache).find(s.with_budget("smoke")).path / runs.POWER_CSV for s in spec]


def set_speeds(cache, label: str, speed: float, crashed: bool = False):
    for f in power_file(cache, label):
        df = pd.read_csv(f)
        df["avg_speed"], df["crashed"] = speed, crashed
        df.to_csv(f, index=False)


def verdict(cache, claim):
    frame = claims.ledger_frame(cache, "smoke", claims=(claim,), n_boot=500)
    return claims.claim_verdicts(frame)[claim.id], frame


def test_changing_one_cached_number_flips_the_verdict(cache):
    set_speeds(cache, "w_c=100", 21.0)
    set_speeds(cache, "w_c=200", 20.0)
    v, frame = verdict(cache, SPEED_CLAIM)
    assert v == HOLDS and frame["ours"].iloc[0] == pytest.approx(1.0)
    f = power_file(cache, "w_c=100")[0]  # one episode of one seed of the faster method becomes very slow:
    df = pd.read_csv(f)  # the resamples that draw that seed say "slower", the others "faster"
    df.loc[0, "avg_speed"] = -1e6
    df.to_csv(f, index=False)
    assert verdict(cache, SPEED_CLAIM)[0] == INCONCLUSIVE
    set_speeds(cache, "w_c=100", 19.0)
    assert verdict(cache, SPEED_CLAIM)[0] == FAILS


def test_a_tie_is_inconclusive(cache):
    for label in ("w_c=100", "w_c=200"):  # the same episodes for both methods
        for f, src in zip(power_file(cache, label), power_file(cache, "w_c=100"), strict=True):
            df = pd.read_csv(src)
            df.to_csv(f, index=False)
    v, frame = verdict(cache, SPEED_CLAIM)
    assert v == INCONCLUSIVE and frame["ours"].iloc[0] == 0.0
    assert frame["ci_low"].iloc[0] < 0 < frame["ci_high"].iloc[0]


def test_no_collisions_by_clopper_pearson(cache):
    claim = Claim("X2", "§V-A", "no collisions", "no_collisions", "collision_rate",
                  (vs("table1", "medium", "w_c=100"),))
    set_speeds(cache, "w_c=100", 20.0, crashed=False)
    v, frame = verdict(cache, claim)  # 0 of 1500: upper bound 0.0025 < 0.005
    assert v == HOLDS and frame["ci_high"].iloc[0] == pytest.approx(1 - 0.025 ** (1 / 1500))
    f = power_file(cache, "w_c=100")[0]
    df = pd.read_csv(f)
    df.loc[:9, "crashed"] = True  # 10 of 1500: lower bound above 0.005? no (0.0032): inconclusive
    df.to_csv(f, index=False)
    assert verdict(cache, claim)[0] == INCONCLUSIVE
    df.loc[:39, "crashed"] = True  # 40 of 1500: lower bound 0.019 > 0.005
    df.to_csv(f, index=False)
    assert verdict(cache, claim)[0] == FAILS


def test_a_part_without_its_power_test_waits_and_the_whole_says_so(cache):
    power_file(cache, "w_c=200")[1].unlink()
    v, frame = verdict(cache, SPEED_CLAIM)
    assert v == NOT_RUN and "not cached yet" in frame["reason"].iloc[0]


def test_the_ledger_names_every_claim_and_reads_only_declared_artifacts():
    ids = [c.id for c in claims.CLAIMS]
    assert len(ids) == len(set(ids))
    read = {t[0] for c in claims.CLAIMS for p in c.parts for t in p.terms}
    assert read == set(registry.CLAIM_ARTIFACTS) | {"fig10", "fig12", "fig14"}
    # fig10 / fig12 / fig14 declare the same runs as fig9 / fig11 / fig13, which the claims artifact holds
    for a, b in (("fig10", "fig9"), ("fig12", "fig11"), ("fig14", "fig13")):
        assert registry.get(a).specs() == registry.get(b).specs()
    assert all(c.reason for c in claims.CLAIMS if c.test == "not_testable")
    for c in claims.CLAIMS:  # every series a part names is declared by its artifact
        for p in c.parts:
            for art, mode, series, _ in p.terms:
                assert (mode, series) in {(g.mode, g.label) for g in registry.get(art).groups}, (c.id, series)


def test_an_uncached_ledger_is_all_not_run_yet_or_not_testable(tmp_path):
    (tmp_path / "runs").mkdir()
    frame = claims.ledger_frame(tmp_path, "smoke", n_boot=10)
    assert set(claims.claim_verdicts(frame).values()) == {NOT_RUN, NOT_TESTABLE}
    assert claims.summary_line(frame).startswith("claims: 0 hold, 0 fail, 0 inconclusive, ")
