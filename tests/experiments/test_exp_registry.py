"""The artifact registry: run counts per artifact, sharing, curriculum parents, order, ids."""

import dataclasses

import pytest

from repro import runs
from repro.algos.config import TrainConfig
from repro.experiments import registry
from repro.experiments.errors import NotBuildableError, UnknownArtifactError
from repro.experiments.specs import SEEDS, Budget, RunSpec, topological


def runs_of(*artifact_ids):
    return set(topological(s for a in artifact_ids for s in registry.get(a).specs()))


def test_every_paper_artifact_is_declared():
    assert set(registry.ARTIFACTS) == {"fig1", "fig2", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "table1", "fig9",
                                       "fig10", "fig11", "fig12", "table2", "fig13", "fig14", "table3", "fig15",
                                       "fig16", "figS1", "tableS1", "tableS2", "tableS3", "tableS4", "figS4",
                                       "tableS5", "figS5", "tableS6", "claims", "leaderboard"}
    assert registry.get("fig3").source == "analytic"
    assert registry.get("tables1") is registry.get("tableS1")  # ids are case-insensitive
    assert registry.get("fig16").source == "runs"


def test_the_supervisor_effect_study_adds_the_baseline_at_ten_seeds():
    new = runs_of("tableS6") - runs_of("table2", "table3")
    # 7 more seeds of bs per density (DECISIONS.md §2), Hard from the same seed's Medium baseline
    assert len(new) == 21 and all(s.config.tn is None and s.config.reward == "local" for s in new)
    assert {s.config.seed for s in new} == {1, 2, 3, 4, 5, 6, 7}
    assert all(s.parent in new for s in new if s.config.mode == "hard")


def test_power_tests_cover_the_tables_and_claims_runs_only():
    used = runs_of("table1", "table2", "table3", "fig11", "fig12", "fig13", "fig14", "fig16", "tableS6")
    assert all(registry.needs_power_test(s) for s in used)
    assert not any(registry.needs_power_test(s) for s in runs_of("tableS1", "tableS2", "tableS3") - used)
    smoke = next(iter(runs_of("tableS6"))).with_budget("smoke")
    assert registry.needs_power_test(smoke)  # at any budget the run was scaled to


def test_stored_action_supplement_shares_the_proposed_runs_with_table2():
    supp, table2 = runs_of("tableS1"), runs_of("table2")
    assert len(supp) == 18 and len(supp - table2) == 9  # the 9 executed-action runs (Medium parents incl.)
    assert all(s.config.stored_action == "executed" for s in supp - table2)
    # DECISIONS.md §3: every supervised run of the paper's artifacts stores the proposal (TrainConfig's default)
    for art in ("table2", "fig11", "fig12", "fig13", "fig14", "table3", "fig15", "fig16"):
        assert all(getattr(s.config, "stored_action", "proposed") == "proposed" for s in runs_of(art))


def test_run_counts_and_sharing():
    fig8 = runs_of("fig8")
    assert len(fig8) == 18
    assert len(runs_of("fig8", "table1") - fig8) == 12  # w_c = 200 is fig8's Medium local run
    before = runs_of("fig8", "table1")
    assert len(runs_of("fig9") - before) == 3  # Hard from scratch is fig8's; the parents too
    assert runs_of("fig10") == runs_of("fig9")
    before |= runs_of("fig9")
    assert len(runs_of("fig11") - before) == 72  # 8 T_n x 3 modes x 3 seeds; bs is shared
    assert runs_of("fig12") == runs_of("table2") == runs_of("fig11")
    before |= runs_of("fig11")
    # 3 MARL benchmarks x 3 modes x 10 seeds, and bs + T_n = 8 for the 7 seeds beyond the paper's 3
    assert len(runs_of("fig13") - before) == 90 + 7 * 3
    assert len(runs_of("table3") - before) == 90 + 21 + 3  # + MPC: one evaluation per density
    assert runs_of("fig15") <= before
    mpc = {s for s in runs_of("table3") if s.config.algo == "mpc"}
    assert runs_of("tableS4") == runs_of("figS4") == runs_of("table3") - mpc
    assert len(runs_of("tableS3") - runs_of("table3")) == 18  # the coded runs; the standard ones are Table III's
    assert len(runs_of("tableS5") - runs_of("table3")) == 9  # BenchMARL's MAPPO; our MAPPO's are Table III's
    # + stored-action supplement, fig16, coded benchmarks, Table II as coded, the baseline at 10 seeds (tableS6),
    # BenchMARL's MAPPO; the leaderboard: every algorithm of the table at Table III's 10 seeds (BenchMARL's MAPPO:
    # 7 seeds beyond tableS5's 3, per mode), the rest Table III's runs
    assert len(runs_of("leaderboard") - runs_of("table3") - runs_of("tableS5")) == 7 * 3
    assert len(runs_of(*registry.ARTIFACTS)) == 18 + 12 + 3 + 72 + 114 + 9 + 18 + 18 + 72 + 21 + 9 + 21


def test_table2_as_coded_is_the_legacy_supervisor_at_every_horizon():
    table2, coded = runs_of("table2"), runs_of("tableS2")
    legacy = coded - table2
    assert len(legacy) == 72 and coded & table2 == {s for s in table2 if s.config.tn is None}  # bs is shared
    assert all(s.config.supervisor_mode == "legacy" and s.config.tn in registry.T_N for s in legacy)
    assert all(s.parent in legacy for s in legacy if s.config.mode == "hard")  # Hard from the legacy Medium run
    t2 = {(g.mode, g.label) for g in registry.get("table2").groups}
    assert {(g.mode, g.label) for g in registry.get("tableS2").groups} == t2  # the same cells
    child = next(s for s in legacy if s.config.mode == "hard" and s.config.tn == 8 and s.config.seed == 0)
    cfg = child.train_config("data")
    assert cfg.supervisor_mode == "legacy" and cfg.stored_action == "proposed"
    assert runs.run_id(cfg).startswith("ma2c-hard-local-wc200-tn8-legacy-store-proposed-s0-cur-")


def test_table1_w_c_200_is_the_fig8_medium_local_run():
    t1 = {g.label: g.specs for g in registry.get("table1").groups}
    fig8 = {(g.mode, g.label): g.specs for g in registry.get("fig8").groups}
    assert t1["w_c=200"] == fig8[("medium", "bs (local reward)")]


def test_curriculum_parents_are_the_medium_runs_with_same_config_and_seed():
    for aid in ("fig9", "fig11", "table3"):
        for g in registry.get(aid).groups:
            for s in g.specs:
                if s.config.algo != "ma2c":
                    assert s.parent is None  # benchmarks start from scratch
                    continue
                if aid == "fig9" and g.label == "bs":
                    assert s.parent is None
                    continue
                if s.config.mode != "hard":
                    assert s.parent is None
                    continue
                p = s.parent
                assert p is not None and p.config.mode == "medium" and p.parent is None
                assert dataclasses.replace(p.config, mode="hard") == s.config  # the same config but for the mode
    # fig8 and table1 are from scratch
    assert all(s.parent is None for a in ("fig8", "table1") for s in registry.get(a).specs())


def test_seeds_and_budgets():
    for g in registry.get("table2").groups:
        assert tuple(s.config.seed for s in g.specs) == SEEDS
    smoke = registry.runs_for(["fig9"], "smoke")
    assert all(s.config.episodes == 400 and s.config.eval_every == 200 for s in smoke)
    assert all(s.parent.config.episodes == 400 for s in smoke if s.parent)
    full = registry.runs_for(["fig9"], "full")
    assert all(s.config.episodes == 20000 and s.config.eval_every == 200 and s.config.eval_episodes == 3 for s in full)


def test_runs_for_is_topological_and_unique():
    order = registry.runs_for(["fig11", "fig9", "fig8"], "full")
    assert len(order) == len(set(order)) == 18 + 3 + 72  # the medium parents are fig8 and fig11 runs
    pos = {s: i for i, s in enumerate(order)}
    for s in order:
        if s.parent is not None:
            assert pos[s.parent] < pos[s]


def test_run_ids_match_the_training_api():
    specs = registry.runs_for(["fig11", "table1", "fig8"], "full")
    rids = [s.run_id for s in specs]
    assert len(set(rids)) == len(specs)
    child = next(s for s in specs if s.parent is not None and s.config.tn == 8)
    cfg = child.train_config("somewhere")
    assert isinstance(cfg, TrainConfig) and child.config.init_from is None  # a copy: the spec keeps its config
    assert cfg.init_from == f"somewhere/runs/{child.parent.run_id}"
    assert runs.run_id(cfg) == child.run_id
    # the id does not depend on where the data lives
    assert runs.run_id(child.train_config("/elsewhere")) == child.run_id
    assert child.run_id.startswith("ma2c-hard-local-wc200-tn8-store-proposed-s0-cur-")
    assert child.run_id == f"{child.name}-{runs.config_hash(cfg)}"  # one name: the run's
    # every other TrainConfig field keeps its default
    defaults = TrainConfig()
    for f in dataclasses.fields(TrainConfig):
        if f.name not in ("mode", "seed", "reward", "w_c", "tn", "episodes", "init_from", "eval_every",
                          "eval_episodes", "algo", "backend"):
            assert getattr(cfg, f.name) == getattr(defaults, f.name)


def test_get_and_unknown():
    assert registry.get(8).id == registry.get("8").id == "fig8"
    assert registry.get(1, "table").id == "table1"
    assert registry.get("FIG9").id == "fig9"
    with pytest.raises(UnknownArtifactError, match="unknown artifact 'fig99'"):
        registry.get(99)


def test_an_unbuildable_artifact_fails_with_one_line_and_is_skipped_by_all(monkeypatch):
    monkeypatch.setattr(registry, "ARTIFACTS", {**registry.ARTIFACTS, "figX": dataclasses.replace(
        registry.get("fig16"), id="figX", source="not_buildable", reason="not built yet")})
    monkeypatch.setattr(registry, "_BY_LOWER", {k.lower(): k for k in registry.ARTIFACTS})
    with pytest.raises(NotBuildableError, match="not built yet"):
        registry.runs_for(["figX"])
    ok, skipped = registry.resolve("all")
    assert [a.id for a, _ in skipped] == ["figX"]
    assert {a.id for a in ok} == set(registry.ARTIFACTS) - {"figX", "fig3", "fig4", "fig7"}  # the analytic ones


def test_policy_episode_only_for_fig15_run():
    (spec,) = registry.get("fig15").specs()
    assert registry.needs_policy_episode(spec)
    assert registry.needs_policy_episode(spec.with_budget("smoke"))
    assert registry.needs_policy_episode(spec.with_budget(Budget("tiny", 20, 10)))
    assert not registry.needs_policy_episode(spec.parent)
    assert not registry.needs_policy_episode(registry.bs("hard", 0, tn=8))


def test_headline_comparison_has_10_seeds_of_the_standard_benchmarks():
    assert registry.HEADLINE_SEEDS[:3] == SEEDS and len(set(registry.HEADLINE_SEEDS)) == 10
    for aid in ("table3", "fig13", "fig14", "tableS4", "figS4"):
        for g in registry.get(aid).groups:
            want = SEEDS[:1] if g.label == "MPC" else registry.HEADLINE_SEEDS
            assert tuple(s.config.seed for s in g.specs) == want, (aid, g.label)
            assert all(getattr(s.config, "variant", "standard") == "standard" for s in g.specs)
    assert registry.get("tableS4").reference == registry.get("figS4").reference == "bs + T_n=8"
    assert {g.label for g in registry.get("tableS4").groups} == {"bs + T_n=8", "MAA2C", "MAPPO", "MAACKTR"}
    easy = {g.label: g.specs for g in registry.get("table3").groups if g.mode == "easy"}
    assert easy["MAPPO"][0].run_id.startswith("mappo-easy-global-wc200-standard-s0-")
    assert easy["MAACKTR"][0].name == "maacktr-easy-global-wc200-standard-s0"


def test_variant_supplement_pins_the_coded_runs_to_their_cached_ids():
    groups = {(g.mode, g.label): g.specs for g in registry.get("tableS3").groups}
    assert {label for _, label in groups} == {"MAPPO (coded)", "MAPPO (standard)", "MAACKTR (coded)",
                                             "MAACKTR (standard)"}
    for specs in groups.values():
        assert tuple(s.config.seed for s in specs) == SEEDS
    # the run ids of the committed cache (data/INDEX.csv): the coded variant is today's code, same hash
    assert groups[("easy", "MAPPO (coded)")][0].run_id == "mappo-easy-global-wc200-s0-9e007627"
    assert groups[("hard", "MAACKTR (coded)")][2].run_id == "maacktr-hard-global-wc200-s2021-1b405180"
    table3 = {(g.mode, g.label): g.specs for g in registry.get("table3").groups}
    assert groups[("medium", "MAPPO (standard)")] == table3[("medium", "MAPPO")][:3]  # shared runs


def test_a_spec_has_its_runs_one_name():
    specs = registry.runs_for(list(registry.ARTIFACTS), "full")
    for s in specs:
        cfg = s.train_config()
        assert s.name == runs.run_name(cfg) and s.run_id == f"{s.name}-{runs.config_hash(cfg)}"
        assert s.name.endswith("-cur") == (s.parent is not None)  # the committed run ids' curriculum suffix
    assert len({s.name for s in specs}) == len(specs)  # a name tells the grid's runs apart (missing-run messages)


def test_a_spec_holds_its_config_by_value():
    a = registry.bs("hard", 0, tn=8, curriculum=True)
    b = RunSpec(TrainConfig(mode="hard", tn=8), RunSpec(TrainConfig(mode="medium", tn=8)))  # declared apart
    assert a == b and hash(a) == hash(b) and a.config is not b.config and len({a, b}) == 1
    assert registry.bs("hard", 0, tn=8, curriculum=True, stored_action="executed") != a
    assert registry.bs("easy", 0, stored_action="executed") == registry.bs("easy", 0)  # no supervisor: one rule
    assert a.with_budget("smoke").config.episodes == 400 and a.config.episodes == 20000  # a new spec, a new config
    with pytest.raises(ValueError, match="parent spec"):
        RunSpec(TrainConfig(init_from="data/runs/x"))


def test_the_independent_mappo_cross_check_shares_our_mappo_runs():
    """tableS5 / figS5 (issue 30): BenchMARL's MAPPO x 3 densities x the paper's 3 seeds beside the standard MAPPO
    runs of Table III (the same run ids: nothing of ours is retrained), aggregated with BenchMARL's as reference."""
    from repro.scenario import MODES

    table, figure = registry.get("tableS5"), registry.get("figS5")
    assert table.groups == figure.groups and table.metric == "aggregate" and figure.metric == "eval_return"
    assert table.reference == "MAPPO (BenchMARL)" and table.algos == ("mappo", "benchmarl-mappo")
    table3 = {s.run_id for s in registry.get("table3").specs()}
    ours = [s for s in table.specs() if s.config.algo == "mappo"]
    theirs = [s for s in table.specs() if s.config.algo == "benchmarl-mappo"]
    assert len(ours) == len(theirs) == 9 and {s.run_id for s in ours} <= table3
    assert {(s.config.mode, s.config.seed) for s in theirs} == {(m, seed) for m in MODES for seed in SEEDS}
    assert all(s.config.reward == "global" and s.config.tn is None for s in theirs)
    assert len(registry.runs_for("tableS5")) == 18
