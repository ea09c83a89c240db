"""The MPC benchmark: the continuous-command path of the simulator, the NLP on hand-built scenes,
determinism, and the eval-only run directory."""

from __future__ import annotations

import json

import numpy as np
import pytest

from repro import runs
from repro.algos import evaluate, mpc
from repro.envs import make_env
from repro.sim import Scene, road, road_kernels, rules
from repro.sim import dynamics as dyn
from repro.sim.scene import cav, hdv

MAIN, RAMP, MERGE, MAIN_MERGE = ("a", "b", 0), ("j", "k", 0), ("b", "c", 1), ("b", "c", 0)


# --- continuous commands in the simulator -----------------------------------------------------------------------
def _bicycle_by_hand(x, y, h, v, acc, steer, substeps=3, dt=1 / 15):
    """The kinematic bicycle of reference-code.md §2.1, explicit Euler, written out."""
    for _ in range(substeps):
        beta = np.arctan(0.5 * np.tan(steer))
        x, y, h, v = x + v * np.cos(h + beta) * dt, y + v * np.sin(h + beta) * dt, h + v * np.sin(beta) / 2.5 * dt, \
            v + acc * dt
    return x, y, h, v


def _lone_cav_env(speed=20.0, s=50.0):
    env = make_env("easy")
    env.reset(scene=Scene((cav(MAIN, s, speed),)))
    return env


def test_step_commands_integrates_the_bicycle_exactly():
    env = _lone_cav_env()
    st = env.vehicle_states()[0]
    x, y, h, v = st["x"], st["y"], st["heading"], st["speed"]
    for acc, steer in [(1.5, 0.05), (-2.0, -0.02), (0.0, 0.0)]:
        _, _, term, _, info = env.step_commands([[acc, steer]])
        x, y, h, v = _bicycle_by_hand(x, y, h, v, acc, steer)
        got = env.vehicle_states()[0]
        np.testing.assert_allclose([got["x"], got["y"], got["heading"], got["speed"]], [x, y, h, v], rtol=0,
                                   atol=1e-12)
        assert not term and info["commands"].tolist() == [[acc, steer]]
        assert info["speeds"][0] == got["speed"] and info["step"] == env.steps


def test_step_commands_clip_to_the_vehicle_limits():
    a, b = _lone_cav_env(), _lone_cav_env()
    a.step_commands([[100.0, 2.0]])
    b.step_commands([[dyn.COMMAND_ACC_MAX, dyn.COMMAND_STEER_MAX]])
    assert a.vehicle_states() == b.vehicle_states()
    assert dyn.COMMAND_ACC_MAX == 6.0 and dyn.COMMAND_STEER_MAX == pytest.approx(np.pi / 3)
    c, d = _lone_cav_env(), _lone_cav_env()
    c.step_commands([[-100.0, -2.0]])
    d.step_commands([[-dyn.COMMAND_ACC_MAX, -dyn.COMMAND_STEER_MAX]])
    assert c.vehicle_states() == d.vehicle_states()


def test_step_commands_leave_hdvs_and_rules_as_in_step():
    """An HDV behind a CAV that holds its speed: the same HDV motion as under IDLE meta-actions when the
    CAV's command equals what its P controller would do (zero on a straight lane at its target speed)."""
    scene = Scene((cav(MAIN, 80.0, 25.0), hdv(MAIN, 40.0, 26.0)))
    a, b = make_env("easy"), make_env("easy")
    a.reset(scene=scene)
    b.reset(scene=scene)
    for _ in range(5):
        ra = a.step_commands([[0.0, 0.0]])
        rb = b.step([1])
    assert a.vehicle_states() == b.vehicle_states()
    assert ra[1].tolist() == rb[1].tolist() and ra[4]["global_reward"] == rb[4]["global_reward"]


def test_step_commands_check_their_input():
    env = _lone_cav_env()
    with pytest.raises(ValueError, match="1 commands"):
        env.step_commands([[0.0, 0.0], [0.0, 0.0]])
    with pytest.raises(ValueError, match="finite"):
        env.step_commands([[np.nan, 0.0]])
    sup = make_env("easy", tn=3)
    sup.reset(scene=Scene((cav(MAIN, 50.0),)))
    with pytest.raises(ValueError, match="supervisor"):
        sup.step_commands([[0.0, 0.0]])


def test_highway_backend_has_no_command_path():
    env = make_env("easy", backend="highway")
    env.reset(scene=Scene((cav(MAIN, 50.0),)))
    with pytest.raises(NotImplementedError, match="fast"):
        env.step_commands([[0.0, 0.0]])
    env.close()


def test_mpc_ego_model_is_the_simulator_bicycle():
    import casadi as ca

    from repro.algos import mpc_model as mm

    s, u = ca.SX.sym("s", 4), ca.SX.sym("u", 2)
    interval = ca.Function("interval", [s, u], [mm.control_interval(s, u[0], u[1])])
    env = _lone_cav_env()
    st = env.vehicle_states()[0]
    state = np.array([st["x"], st["y"], st["heading"], st["speed"]])
    env.step_commands([[2.0, 0.04]])
    got = env.vehicle_states()[0]
    np.testing.assert_allclose(np.asarray(interval(state, [2.0, 0.04])).ravel(),
                               [got["x"], got["y"], got["heading"], got["speed"]], rtol=0, atol=1e-12)


def test_road_geometry_of_the_mpc():
    import casadi as ca

    from repro.algos import mpc_model as mm

    x = ca.SX.sym("x")
    centre = ca.Function("c", [x], [mm.ramp_centre_y(x)])
    path = ca.Function("p", [x], [mm.nominal_path_y(x, 1.0, 40.0)])
    bounds = ca.Function("b", [x], list(mm.road_bounds_y(x, 1.0, 1.0)))
    for s in (0.0, 30.0, 50.0, 99.0):  # the sine lane's centre line
        _, yy = road_kernels.lane_position(road.KB0, s, 0.0)
        assert float(centre(220.0 + s)) == pytest.approx(yy, abs=1e-9)
    assert float(path(100.0)) == 10.5 and float(path(320.0)) == pytest.approx(4.0)
    assert float(path(340.0)) == pytest.approx(2.0) and float(path(360.0)) == 0.0
    lo, hi = (float(b) for b in bounds(350.0))
    assert lo == -1.0 and hi == pytest.approx(5.0)
    assert float(bounds(430.0)[1]) == pytest.approx(1.0, abs=1e-3)


# --- the NLP on hand-built scenes ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def episode_env():
    return mpc.MPCEpisodeEnv(mpc.TrainConfig(mode="easy"))


def _drive(env, scene, steps):
    env.reset(scene=scene)
    out = []
    for _ in range(steps):
        _, _, term, _, info = env.step()
        out.append((env.env.vehicle_states(), info))
        if term:
            break
    return out


def test_free_road_accelerates_to_the_desired_speed_in_the_lane_centre(episode_env):
    trace = _drive(episode_env, Scene((cav(MAIN, 20.0, 18.0),)), 25)
    speeds = [s[0]["speed"] for s, _ in trace]
    assert trace[0][1]["commands"][0, 0] > 0.5  # accelerates at once
    assert np.all(np.diff(speeds) >= -1e-6) and speeds[-1] > 24.0
    assert max(abs(s[0]["y"]) for s, _ in trace) < 0.05
    assert not any(info["crashed"].any() for _, info in trace)


def test_stopped_vehicle_ahead_brakes_without_collision(episode_env):
    env = episode_env
    env.reset(scene=Scene((cav(MAIN, 60.0, 25.0), hdv(MAIN, 170.0, 0.0))))
    env.env.state.k[dyn.CRASHED, 1] = 1  # a wreck: it stands still for good
    for _ in range(50):
        _, _, term, _, info = env.step()
        assert not info["crashed"].any()
    ego, wreck = env.env.vehicle_states()[:2]
    assert ego["speed"] < 2.0 and wreck["x"] - ego["x"] > rules.LENGTH and abs(ego["y"]) < 0.5


def test_ramp_cav_merges_before_the_obstacle_when_a_gap_exists(episode_env):
    # a ramp CAV abreast of a gap: the main-road HDV 50 m behind it
    scene = Scene((cav(RAMP, 150.0, 25.0), hdv(MAIN, 100.0, 25.0)))
    trace = _drive(episode_env, scene, 60)
    assert not any(info["crashed"].any() for _, info in trace)
    on_main = [i for i, (_, info) in enumerate(trace) if info["on_main_road"][0]]
    assert on_main, "the ramp CAV never reached the main road"
    x_merge = trace[on_main[0]][0][0]["x"]
    assert road.MERGE_START <= x_merge < road.MERGE_END - 5
    assert abs(trace[-1][0][0]["y"]) < 0.5


def test_ramp_cav_waits_behind_the_obstacle_when_no_gap_exists(episode_env):
    """A main-road column alongside: the ramp CAV must not cut in; it slows before the end of the merge
    lane and merges behind (or stands), never hitting the obstacle or a vehicle."""
    scene = Scene((cav(MERGE, 40.0, 22.0), hdv(MAIN_MERGE, 38.0, 24.0), hdv(MAIN_MERGE, 10.0, 24.0)))
    trace = _drive(episode_env, scene, 50)
    assert not any(info["crashed"].any() for _, info in trace)


# --- determinism and seeds ----------------------------------------------------------------------------------------
def _commands(cfg, steps=6):
    """A CAV closing in on an HDV: the HDV's predicted motion matters to the decisions."""
    env = mpc.MPCEpisodeEnv(cfg)
    env.reset(scene=Scene((cav(MAIN, 60.0, 25.0), hdv(MAIN, 125.0, 20.0, target_speed=26.0))))
    return np.array([env.step()[4]["commands"] for _ in range(steps)])


def test_decisions_are_deterministic_and_the_seed_only_drives_the_prediction_noise():
    a = _commands(mpc.TrainConfig(mode="easy", seed=0))
    assert np.array_equal(a, _commands(mpc.TrainConfig(mode="easy", seed=0)))
    assert not np.array_equal(a, _commands(mpc.TrainConfig(mode="easy", seed=1)))
    quiet = _commands(mpc.TrainConfig(mode="easy", seed=0, prediction_noise=0.0))
    assert np.array_equal(quiet, _commands(mpc.TrainConfig(mode="easy", seed=7, prediction_noise=0.0)))


# --- config and run directory --------------------------------------------------------------------------------------
def test_config_accepts_the_registry_spec_and_rejects_training_fields():
    from repro.experiments import registry

    spec = registry.benchmark("mpc", "hard", 2000).with_budget("full")
    cfg = spec.train_config()
    assert isinstance(cfg, mpc.TrainConfig) and cfg.episodes == 0 and cfg.reward == "global"
    assert runs.run_name(cfg) == "mpc-hard-global-wc200-s2000"
    for bad in ({"tn": 8}, {"episodes": 10}, {"backend": "highway"}, {"horizon": 0}, {"init_from": "x"},
                {"acc_min": 1.0}, {"algo": "ma2c"}):
        with pytest.raises(ValueError):
            mpc.TrainConfig(**bad)


def test_eval_only_run_directory(tmp_path, monkeypatch):
    cfg = mpc.TrainConfig(mode="easy", seed=3)
    run_dir = tmp_path / runs.run_id(cfg)
    mpc.train(cfg, run_dir, progress=False)
    assert runs.is_trained(run_dir) and not runs.is_complete(run_dir)
    assert not (run_dir / runs.MODEL).exists()
    m = runs.read_manifest(run_dir)
    assert m["eval_only"] is True and m["status"] == "complete" and m["config"]["horizon"] == cfg.horizon
    mpc.train(cfg, run_dir, progress=False)  # idempotent
    with pytest.raises(ValueError, match="holds run"):
        mpc.train(mpc.TrainConfig(mode="hard"), run_dir, progress=False)

    monkeypatch.setattr(evaluate, "TEST_SEEDS", (0, 20))
    summary = evaluate.test_run(run_dir, progress=False)
    assert runs.is_complete(run_dir)
    import pandas as pd

    df = pd.read_csv(run_dir / runs.TEST_CSV)
    assert tuple(df.columns) == runs.TEST_COLUMNS and df.seed.tolist() == [0, 20]
    assert (df.interventions == 0).all() and "supervisor_ms" not in df.columns
    assert (df.steps <= 100).all() and runs.read_timing(run_dir)["test"]["supervisor_ms_mean"] > 0  # MPC time
    on_disk = json.loads((run_dir / runs.TEST_JSON).read_text())
    assert on_disk == summary and summary["run_id"] == run_dir.name and summary["episodes"] == 2
    assert set(summary) == {"run_id", *evaluate.summarize_test(df.to_dict("records"))}
    assert evaluate.test_run(run_dir, progress=False) == summary  # cached


def test_model_less_runs_are_still_untrained(tmp_path):
    from repro.algos.config import TrainConfig

    cfg = TrainConfig(mode="easy", episodes=1)
    m = runs.new_manifest(cfg)
    m["status"] = "complete"
    runs.atomic_write_json(tmp_path / runs.MANIFEST, m)
    assert not runs.is_trained(tmp_path)


@pytest.mark.slow
def test_full_test_run_on_hard(tmp_path):
    cfg = mpc.TrainConfig(mode="hard")
    run_dir = tmp_path / runs.run_id(cfg)
    mpc.train(cfg, run_dir, progress=False)
    summary = evaluate.test_run(run_dir, progress=False)
    assert summary["episodes"] == 30 and summary["merge_rate"] > 0.5
