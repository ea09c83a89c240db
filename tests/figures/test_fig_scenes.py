"""The scene figures (Fig. 1, 5, 7): drawn from the simulator, and for Fig. 1 / Fig. 5 from the committed run
cache (a test episode replayed with its own generator stream; skipped when the run is not cached)."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from repro import figures
from repro.experiments import registry
from repro.experiments.cache import Cache
from repro.figures import overlap, scenes
from repro.sim import road, rules, scene

DATA = Path(__file__).resolve().parents[2] / "data"


def cached_run(aid: str) -> Path:
    rec = Cache(DATA).find(registry.get(aid).specs()[-1])
    if rec is None or rec.status != "complete":
        pytest.skip(f"{aid}: its run is not complete in data/")
    return rec.path


def drawn(aid: str, columns, out: Path):
    """(its run, its CSV) of a scene figure drawn from the committed cache into ``out``."""
    run = cached_run(aid)
    figures.figure(aid, out=out, data_dir=DATA)
    df = pd.read_csv(out / f"{figures.stem(registry.get(aid))}.csv")
    assert list(df.columns) == columns
    return run, df


def test_scene_figures_are_declared():
    for aid, metric in (("fig1", "scene"), ("fig5", "conflict"), ("fig6", "margins"), ("fig7", "scenario_settings")):
        assert registry.get(aid).metric == metric and registry.get(aid).kind == "figure"
    assert registry.get("fig7").source == "analytic"
    assert registry.get("fig5").specs()[-1].config.tn == 8 and registry.get("fig1").specs()[-1].config.tn is None
    assert registry.get("fig6").specs() == registry.get("fig5").specs()
    # no new runs: the drawn figures draw runs other artifacts already need
    drawn = ("fig1", "fig2", "fig5", "fig6")
    others = {s for a in registry.ARTIFACTS if a not in drawn for s in registry.get(a).specs()}
    assert {s for a in drawn for s in registry.get(a).specs()} <= others
    status = {s.id: s.status for s in figures.figure_list("full", DATA)}
    assert status["fig7"] == "analytic"


def test_settings_are_the_scenarios():
    df = scenes.settings_frame()
    for lanes in road.THROUGH_LANES:
        d = df[df.lanes == lanes]
        spawn = d[d.kind == "spawn"]
        assert len(spawn) == sum(len(pts) for _, pts in scene.SPAWN_BY_LANES[lanes])
        assert set(spawn.lane) == {"-".join(map(str, lane)) for lane, _ in scene.SPAWN_BY_LANES[lanes]}
        ramp = spawn[spawn.lane == "j-k-0"]
        assert ramp.x.tolist() == scene.RAMP_SPAWN.tolist()
        assert set(ramp.y) == {road.RAMP_Y + road.LANE_WIDTH * (lanes - 1)}
        seg = d[d.kind == "segment"]
        assert seg.length_m.tolist() == list(road.ENDS) and seg.length_m.sum() == road.ROAD_END
        dens = d[d.kind == "density"].set_index("mode")
        for mode in scene.MODES:
            (c0, c1), (h0, h1) = scene.density(mode, lanes)
            assert dens.loc[mode, ["cav_min", "cav_max", "hdv_min", "hdv_max"]].tolist() == [c0, c1, h0, h1]


def test_fig7_files(tmp_path):
    built = figures.figure(7, out=tmp_path)
    assert [p.name for p in built] == ["fig07.png", "fig07.pdf", "fig07.csv"] and built.missing == []


def test_nearest_other():
    traj = np.zeros((4, 3, 2))
    traj[2] = [[100.0, 0.0], [104.0, 0.0], [130.0, 0.0]]
    assert scenes.nearest_other(traj, 0, 2, obstacle=(420.0, 4.0)) == 1
    assert scenes.nearest_other(traj, 2, 2, obstacle=(132.0, 0.0)) == -1  # the obstacle is nearer
    assert scenes.nearest_other(traj, 2, 2, obstacle=(420.0, 4.0)) == 1


def test_fig1_is_a_state_of_the_first_test_episode(tmp_path):
    run = cached_run("fig1")
    figures.figure(1, out=tmp_path, data_dir=DATA)
    df = pd.read_csv(tmp_path / "fig01.csv")
    test = pd.read_csv(run / "test.csv")
    assert list(df.columns) == scenes.SCENE_COLUMNS and (df.run == run.name).all()
    assert (df.test_seed == test.seed[0]).all() and (df.kind == "cav").sum() == test.n_cav[0]
    assert df.step.nunique() == 1 and 0 <= df.step[0] <= test.steps[0]
    assert list(df.vehicle) == list(range(len(df))) and (df.kind.iloc[: test.n_cav[0]] == "cav").all()
    in_view = ((df.x >= scenes.VIEW[0]) & (df.x <= scenes.VIEW[1])).sum()
    assert in_view >= 3  # the busiest moment of the merge area


def test_fig1_colours_the_vehicles_as_the_videos_do():
    """CAVs and HDVs in repro.scenario's colours, the ones the episode videos draw with (tests/sim/test_video.py)."""
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Rectangle

    from repro.figures.style import paper_style
    from repro.scenario import CAV_COLOR, HDV_COLOR

    df = scenes.scene_frame(cached_run("fig1"))
    with paper_style() as plt:
        fig = scenes.scene(df, plt)
        zoom = fig.axes[1]
        bodies = [p for p in zoom.patches if isinstance(p, Rectangle) and p.get_width() == scenes.CAR_LENGTH]
        drawn = [p.get_facecolor() for p in bodies]
        plt.close(fig)
    assert drawn == [to_rgba(CAV_COLOR if k == "cav" else HDV_COLOR) for k in df.kind]


def test_fig5_is_a_real_supervisor_decision(tmp_path):
    run, df = drawn("fig5", scenes.CONFLICT_COLUMNS, tmp_path)
    meta = df.iloc[0]
    ego, other = int(meta.ego), int(meta.other)
    assert int(meta.proposed) != int(meta.executed) and other != ego
    test = pd.read_csv(run / "test.csv").set_index("seed")
    assert test.loc[int(meta.test_seed), "interventions"] > 0
    # the candidates: the proposal's prediction crashes, the executed action is the best candidate
    cand = df[df.kind == "candidate"].set_index("action")
    k = int(cand.crash_substep[int(meta.proposed)])
    assert 1 <= k <= 3 * int(meta.tn) and cand.valid[int(meta.executed)] == 1
    best = cand[cand.valid == 1].assign(key=lambda c: np.where(c.crash_substep < 0, 10**6, c.crash_substep))
    assert cand.crash_substep[int(meta.executed)] == -1 or best.key.max() == best.key[int(meta.executed)]
    # the trajectories: row 0 is the scene, and at the collision sub-step the other vehicle is the ego's nearest
    scene_now = df[df.kind == "scene"].set_index("vehicle")
    prop = df[df.kind == "proposal"]
    for v in (ego, other):
        first = prop[(prop.vehicle == v) & (prop.substep == 0)].iloc[0]
        assert (first.x, first.y) == pytest.approx((scene_now.x[v], scene_now.y[v]), abs=1e-6)
        assert prop[prop.vehicle == v].substep.tolist() == list(range(3 * int(meta.tn) + 1))
    at = prop[prop.substep == k].set_index("vehicle")
    gap = np.hypot(at.x[ego] - at.x[other], at.y[ego] - at.y[other])
    assert gap < 2 * rules.LENGTH
    repl = df[(df.kind == "replacement") & (df.vehicle == ego)]
    assert (repl.action == int(meta.executed)).all() and len(repl) == 3 * int(meta.tn) + 1


def test_replays_must_reproduce_the_test_episode(tmp_path):
    """A replay that scores another return than test.csv is refused (the stream or the env differ)."""
    import shutil

    from repro.experiments import replay

    run = cached_run("fig5")
    copy = tmp_path / run.name
    shutil.copytree(run, copy)
    test = pd.read_csv(copy / "test.csv")
    rows = []
    assert replay.replay_test_episode(replay.load_run(copy), 1, lambda env, pre, info: rows.append(info["step"]))
    assert rows == list(range(int(test.steps[1]) + 1))
    test.loc[1, "return"] += 1e-6
    test.to_csv(copy / "test.csv", index=False)
    with pytest.raises(RuntimeError, match="test episode 1"):
        replay.replay_test_episode(replay.load_run(copy), 1, lambda env, pre, info: None)


def test_the_report_reproduces_the_env_decisions():
    from repro.experiments import replay

    run = replay.load_run(cached_run("fig5"))
    seen = []

    def check(env, pre, info):
        if pre is not None and info["interventions"].any():
            rep = replay.supervisor_report(pre, info["proposed_actions"], env.tn)
            assert rep.executed.tolist() == info["executed_actions"].tolist()
            seen.append(info["step"])

    replay.replay_test_episode(run, 1, check)
    assert len(seen) > 0


def test_action_logs_are_the_policys_proposals(tmp_path):
    """Every committed action log (what the scene figures replay without torch) is re-derived: the run
    replayed from its policy and test stream writes the same bytes."""
    import shutil

    from repro.experiments import replay

    logs = sorted(DATA.glob(f"runs/*/{replay.ACTION_LOG_DIR}/*.csv"))
    assert {p.parents[1].name for p in logs} >= {cached_run("fig1").name, cached_run("fig5").name}
    for log in logs:
        copy = tmp_path / log.parents[1].name
        if not copy.exists():
            shutil.copytree(log.parents[1], copy, ignore=shutil.ignore_patterns(replay.ACTION_LOG_DIR))
        index = int(log.stem)
        replay.replay_test_episode(replay.load_run(copy), index, lambda env, pre, info: None)
        assert replay.action_log_path(copy, index).read_bytes() == log.read_bytes(), log


def test_an_action_log_that_is_not_the_policys_is_refused(tmp_path):
    import shutil

    from repro.errors import DamagedFileError
    from repro.experiments import replay

    run = cached_run("fig1")
    copy = tmp_path / run.name
    shutil.copytree(run, copy)
    log = replay.action_log_path(copy, 0)
    actions = replay.read_action_log(log)
    assert actions.shape[1] == pd.read_csv(copy / "test.csv").n_cav[0]
    actions[5, 0] = (actions[5, 0] + 1) % 5
    replay.write_action_log(log, actions.tolist())
    with pytest.raises(RuntimeError, match="action log"):
        replay.replay_test_episode(replay.load_run(copy), 0, lambda env, pre, info: None)
    log.write_text("step,cav_0\n0,1\n2,3\n")  # a skipped step
    with pytest.raises(DamagedFileError, match="not an action log.*delete it"):
        replay.replay_test_episode(replay.load_run(copy), 0, lambda env, pre, info: None)


def test_fig6_margins_are_the_supervisors(tmp_path, drawn_texts):
    """Fig. 6's numbers are the supervisor's scores of turning left and keeping straight at a real decision."""
    from repro.experiments import replay

    run, df = drawn("fig6", scenes.MARGIN_COLUMNS, tmp_path)
    meta = df.iloc[0]
    ego, tn = int(meta.ego), int(meta.tn)
    row, step, pre, proposed, found = scenes.find_margin_scene(run)
    assert (int(row["seed"]), step, found) == (meta.test_seed, meta.step, ego) and scenes.margin_ego(pre.state) == ego
    rep = replay.supervisor_report(pre, proposed, tn)
    assert (rep.proposed[ego], rep.executed[ego]) == (meta.proposed, meta.executed)
    scene_now = df[df.kind == "scene"].set_index("vehicle")
    for case, action in scenes.MARGIN_CASES:
        d = df[df.case == case]
        assert (d.action == action).all() and rep.valid[ego, action]
        summary = d[d.kind == "summary"].iloc[0]
        k, setter = int(summary.substep), int(summary.vehicle)
        assert summary.margin == pytest.approx(rep.margins[ego, action], abs=1e-6)
        assert summary.crash_substep == rep.candidate_conflict[ego, action]
        m = d[d.kind == "margin"].sort_values("substep")
        assert m.substep.tolist() == list(range(1, 3 * tn + 1))
        scored = m.margin.to_numpy()[: int(summary.crash_substep)] if summary.crash_substep > 0 else m.margin.to_numpy()
        assert scored.min() == pytest.approx(summary.margin, abs=1e-6) and int(np.argmin(scored)) + 1 == k
        traj = d[d.kind == "trajectory"]
        for v in scene_now.index:  # the prediction starts from the scene and is the report's
            t = traj[traj.vehicle == v].sort_values("substep")
            assert np.allclose(t[["x", "y"]].to_numpy(), rep.trajectories[ego, action, :, v], atol=1e-6)
            assert (t.x.iloc[0], t.y.iloc[0]) == pytest.approx((scene_now.x[v], scene_now.y[v]), abs=1e-6)
        at = traj[traj.substep == k].set_index("vehicle")
        assert abs(at.x[setter] - at.x[ego]) == pytest.approx(summary.margin, abs=2e-6)
        considered = d[d.kind == "considered"]
        if case == "lane_change":  # the four neighbour slots; the margin is the nearest of them
            assert len(considered) == 4 and setter in considered.vehicle.tolist()
            assert (abs(considered.x - at.x[ego]) >= summary.margin - 1e-6).all()
        else:  # the vehicle ahead
            assert considered.vehicle.tolist() == [setter] and at.x[setter] > at.x[ego]
    texts = drawn_texts(scenes.margins, df)
    for case, _ in scenes.MARGIN_CASES:
        assert f"= {df[(df.case == case) & (df.kind == 'summary')].margin.iloc[0]:.2f} m" in texts


@pytest.mark.skipif(overlap.cores() < 2, reason="one core: the frame is built in this process")
@pytest.mark.parametrize("n", [5, 6])
def test_drawing_a_scene_figure_loads_no_simulator(tmp_path, n):
    """Fig. 5 and 6 are built in a forked child (repro.figures.overlap): the fresh process that draws them imports
    no numba (nor torch), or its 0.3-0.8 s would come back on top of the build."""
    import subprocess
    import sys

    cached_run(f"fig{n}")
    code = (f"import sys; from repro.figures import figure; figure({n}, out=sys.argv[1], data_dir=sys.argv[2]); "
            "print(sorted(m for m in ('numba', 'torch', 'repro.sim.rules') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path), str(DATA)], check=True, capture_output=True,
                         text=True).stdout.split("\n")
    assert out[-2] == "[]"
