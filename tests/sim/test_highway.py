"""The highway backend's dynamics and episode logic, the gymnasium view and the rollout CSV."""

import csv
import math
import random
import warnings

import gymnasium
import numpy as np
import pytest
from highway_env.road.lane import AbstractLane, SineLane, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle

from repro.envs import make_env
from repro.scenario import CAV_COLOR, HDV_COLOR, rgb255
from repro.sim import Scene, road, road_kernels, rules
from repro.sim.gym_env import MergeGymEnv
from repro.sim.highway import HighwayMergeEnv, MergeCAV, MergeHDV, render_state
from repro.sim.rollout import COLUMNS, rollout
from repro.sim.scene import cav, hdv

AB0, BC0, BC1, CD0 = ("a", "b", 0), ("b", "c", 0), ("b", "c", 1), ("c", "d", 0)
JK0, KB0 = ("j", "k", 0), ("k", "b", 0)
DT = 1 / 15
IDLE = rules.IDLE


def start(*vehicles, mode="hard", **config):
    env = make_env(mode, backend="highway", **config)
    env.reset(scene=Scene(vehicles))
    return env


def run_idle(env, until=None, max_steps=100):
    """Step with all-IDLE until ``until(env)`` holds or the episode ends; returns (steps, terminated)."""
    for _ in range(max_steps):
        _, _, terminated, _, _ = env.step(np.full(env.n_cav, IDLE))
        if terminated or (until is not None and until(env)):
            return env.steps, terminated
    return env.steps, False


def lane(env, i):
    return road.LANES[int(env.arrays()[4][i])].index


# --- construction ------------------------------------------------------------------------------------
def test_backend_classes_and_arrays():
    env = start(cav(AB0, 100, 26.2), cav(JK0, 50, 25.4), hdv(AB0, 50, 26.5), hdv(KB0, 10, 25.5))
    assert isinstance(env, HighwayMergeEnv) and env.backend == "highway"
    assert [type(v) for v in env.vehicles] == [MergeCAV, MergeCAV, MergeHDV, MergeHDV]
    x, y, h, v, lane_code, crashed, is_cav, sidx = env.arrays()
    assert [a.dtype for a in (x, y, h, v, lane_code, crashed, is_cav, sidx)] == \
        [np.float64] * 4 + [np.int64, np.bool_, np.bool_, np.int64]
    assert x.tolist()[:3] == [100.0, 50.0, 50.0] and y.tolist()[:3] == [0.0, 10.5, 0.0]
    assert [road.LANES[c].index for c in lane_code] == [AB0, JK0, AB0, KB0]
    assert is_cav.tolist() == [True, True, False, False] and sidx.tolist() == [3, 3, -1, -1]
    # targets: CAV = nearest speed level, HDV = its own initial speed, no lane speed limit
    assert [c.target_speed for c in env.cavs] == [25.0, 25.0]
    assert [d.target_speed for d in env.hdvs] == [26.5, 25.5]
    assert all(lane_.speed_limit is None for lane_ in env.network.lanes_list())
    assert env.obstacle.position.tolist() == [420.0, 4.0]
    assert (env.obstacle.LENGTH, env.obstacle.WIDTH) == (2, 2)
    # HDV lane-change timers start at (x + y) * pi mod 1
    assert [d.timer for d in env.hdvs] == [((x[i] + y[i]) * math.pi) % 1.0 for i in (2, 3)]
    assert env.hdvs[0].timer == (50.0 * math.pi) % 1.0


def test_network_order_matches_the_lane_table():
    env = start(cav(AB0, 0))
    assert list(env.network.lanes_dict()) == [spec.index for spec in road.LANES]
    for spec in road.LANES:
        lane_ = env.network.get_lane(spec.index)
        assert lane_.forbidden == spec.forbidden and lane_.width == 4.0


def test_closest_lane_matches_the_numba_geometry():
    env = start(cav(AB0, 0))
    rng = np.random.default_rng(0)
    for x, y, h in zip(rng.uniform(-10, 530, 400), rng.uniform(-3, 13, 400), rng.uniform(-0.3, 0.3, 400),
                       strict=True):
        expected = road.LANES[road_kernels.closest_lane(x, y, h)].index
        assert env.network.get_closest_lane_index(np.array([x, y]), h) == expected


def test_float_overrides_agree_with_highway_env():
    """Where the fork did not change highway-env, the float rewrites return highway-env's own results
    (to the last few ulps: numpy's SIMD scalar functions and the C library differ there)."""
    env = make_env("hard", backend="highway")
    env.reset(seed=4)
    run_idle(env, max_steps=25)
    net, road_ = env.network, env.road
    for v in env.vehicles:
        p, h = v.position, v.heading
        for lane_ in net.lanes_list():
            base = SineLane if isinstance(lane_, SineLane) else StraightLane
            np.testing.assert_allclose(lane_.local_coordinates(p), base.local_coordinates(lane_, p),
                                       atol=1e-12)
            assert lane_.heading_at(p[0]) == pytest.approx(base.heading_at(lane_, p[0]), abs=1e-15)
            np.testing.assert_allclose(lane_.position(30.0, 1.5), base.position(lane_, 30.0, 1.5),
                                       atol=1e-12)
            assert lane_.distance_with_heading(p, h) == pytest.approx(
                AbstractLane.distance_with_heading(lane_, p, h), abs=1e-12)
        assert net.get_closest_lane_index(p, h) == RoadNetwork.get_closest_lane_index(net, p, h)
        for index in net.lanes_dict():
            assert road_.neighbour_vehicles(v, index) == Road.neighbour_vehicles(road_, v, index)
        for d in env.hdvs:
            front, _ = road_.neighbour_vehicles(v)
            stock = IDMVehicle.acceleration(d, v, front)
            assert d.acceleration(v, front) == pytest.approx(stock, abs=1e-12)
            if front is not None:
                stock = IDMVehicle.desired_gap(d, v, front)
                assert d.desired_gap(v, front) == pytest.approx(stock, abs=1e-12)
        # the one deliberate difference: 1.12 converts the slip angle, the fork does not
        beta = v.steering_control(v.target_lane_index)
        assert ControlledVehicle.steering_control(v, v.target_lane_index) == pytest.approx(
            math.atan(2 * math.tan(beta)), abs=1e-12)


# --- dynamics ----------------------------------------------------------------------------------------
def test_meta_action_once_per_step_and_speed_controller():
    env = start(cav(AB0, 10, 25))
    env.step([rules.FASTER])
    v = 25.0
    for _ in range(3):
        v = v + ControlledVehicle.KP_A * (30.0 - v) * DT
    assert env.cavs[0].target_speed == 30.0 and env.cavs[0].speed_index == 4
    assert env.arrays()[3][0] == v


def test_steering_is_the_slip_angle():
    """The fork feeds the slip angle to the wheels (1.12 would use atan(2 tan(beta)))."""
    env = start(cav(BC1, 10, 25))
    env.cavs[0].act("LANE_LEFT")
    assert env.cavs[0].target_lane_index == BC0
    heading_command = math.asin(-ControlledVehicle.KP_LATERAL * 4.0 / 25.0)
    expected = math.asin(2.5 / 25.0 * (5.0 * heading_command))
    assert env.cavs[0].action["steering"] == expected
    assert expected == pytest.approx(-0.1353, abs=1e-4)


def test_hdv_keeps_its_initial_speed_as_target():
    env = start(cav(AB0, 10, 25), hdv(JK0, 20, 27.0))
    run_idle(env, max_steps=10)
    assert env.arrays()[3][1] == 27.0  # highway-env 1.12 lanes would cap it to 20 m/s


def test_episode_ends_at_step_100_whose_last_step_is_one_substep():
    env = start(cav(AB0, 0, 25))
    for _ in range(99):
        assert not env.step([IDLE])[2]
    _, _, terminated, truncated, _ = env.step([IDLE])
    assert terminated and not truncated and env.steps == 100
    x = 0.0
    for _ in range(99 * 3 + 1):
        x = x + 25.0 * 1.0 * DT
    assert env.arrays()[0][0] == x
    assert lane(env, 0) == CD0


def test_first_cav_crash_ends_the_episode_hdv_crashes_do_not():
    env = start(cav(AB0, 10, 25), hdv(JK0, 100, 25), hdv(JK0, 103, 25))
    _, _, terminated, _, info = env.step([IDLE])
    crashed, v = env.arrays()[5], env.arrays()[3]
    assert crashed.tolist() == [False, True, True] and not terminated and not info["crashed"].any()
    # crashed vehicles brake to a stop: a = -v in every sub-step
    v_crash = v[1]
    env.step([IDLE])
    for _ in range(3):
        v_crash = v_crash + -1.0 * v_crash * DT
    assert env.arrays()[3][1] == v_crash


def test_ramp_cav_that_never_merges_hits_the_obstacle():
    env = start(cav(JK0, 205, 25))
    steps, terminated = run_idle(env)
    x, y, _, v, _, crashed, _, _ = env.arrays()
    assert terminated and steps < 100 and crashed[0]
    assert lane(env, 0) == BC1 and 415.0 < x[0] < 420.0 and v[0] == 0.0
    assert env.obstacle.hit


def test_ramp_cav_merges_with_lane_left():
    env = start(cav(JK0, 205, 25))
    info = env.reset(scene=env.scene)[1]
    for _ in range(100):
        a = rules.LANE_LEFT if info["action_mask"][0, rules.LANE_LEFT] else IDLE
        _, _, terminated, _, info = env.step([a])
        if terminated:
            break
    assert env.steps == 100 and not info["crashed"][0]
    assert lane(env, 0) == CD0 and abs(env.arrays()[1][0]) < 0.05


def test_hdv_merges_by_mobil():
    env = start(cav(AB0, 300, 25), hdv(JK0, 150, 25))
    seen = []

    def merged(e):
        seen.append(lane(e, 1))
        return seen[-1] == BC0

    steps, terminated = run_idle(env, until=merged)
    assert not terminated and seen[-1] == BC0 and BC1 in seen
    assert env.arrays()[0][1] < 420.0 and not env.arrays()[5][1]
    run_idle(env, max_steps=100 - steps)
    assert lane(env, 1) == CD0 and not env.arrays()[5].any()


def test_traffic_state_snapshot_and_supervisor_on_this_backend():
    """The supervisor predicts from ``traffic_state()``; on this backend it decides as on the fast one."""
    fast = make_env("hard", backend="fast", tn=3)
    hw = make_env("hard", backend="highway", tn=3)
    _, info = fast.reset(seed=1)
    hw.reset(seed=1)
    n = hw.n
    sf, sh = fast.traffic_state(), hw.traffic_state()
    assert (sf.n, sf.n_cav) == (sh.n, sh.n_cav)
    np.testing.assert_array_equal(sf.f[:, :n], sh.f[:, :n])
    np.testing.assert_array_equal(sf.k[:, :n], sh.k[:, :n])
    rng = np.random.default_rng(1)
    for _ in range(100):
        a = np.array([rng.choice(np.flatnonzero(m)) for m in info["action_mask"]])
        out_f, out_h = fast.step(a), hw.step(a)
        info = out_f[4]
        assert out_h[4]["executed_actions"].tolist() == info["executed_actions"].tolist()
        assert out_h[0].tolist() == out_f[0].tolist()
        if out_f[2]:
            break


# --- determinism -------------------------------------------------------------------------------------
def test_same_seed_same_scene_and_rollout(tmp_path):
    a = make_env("easy", backend="highway")
    b = make_env("easy", backend="highway")
    assert a.reset(seed=11)[0].tolist() == b.reset(seed=11)[0].tolist()
    assert a.scene == b.scene
    assert a.reset(seed=12)[1] is not None and a.scene != b.scene
    p1 = rollout(make_env("easy", backend="highway"), 3, "random", tmp_path / "a.csv")
    p2 = rollout(make_env("easy", backend="highway"), 3, "random", tmp_path / "b.csv")
    p3 = rollout(make_env("easy", backend="highway"), 4, "random", tmp_path / "c.csv")
    assert p1.read_bytes() == p2.read_bytes()
    assert p1.read_bytes() != p3.read_bytes()


def test_no_global_random_state_is_used(tmp_path):
    np.random.seed(1)
    random.seed(1)
    np_state, py_state = np.random.get_state()[1].copy(), random.getstate()
    rollout(make_env("hard", backend="highway"), 2, "random", tmp_path / "r.csv")
    assert (np.random.get_state()[1] == np_state).all() and random.getstate() == py_state


# --- rollout CSV -----------------------------------------------------------------------------------
def test_rollout_csv(tmp_path):
    out = rollout(make_env("medium", backend="highway"), 5, "idle", tmp_path / "sub" / "idle.csv")
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["idle.csv"]  # no temporary file left
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == COLUMNS
    env = make_env("medium", backend="highway")
    env.reset(seed=5)
    n, n_cav = env.n, env.n_cav
    steps = int(rows[-1]["step"])
    assert len(rows) == n * (steps + 1)
    first = rows[:n]
    assert [r["kind"] for r in first] == ["cav"] * n_cav + ["hdv"] * (n - n_cav)
    assert [float(r["x"]) for r in first] == env.arrays()[0].tolist()
    assert all(r["action"] == "" and r["reward"] == "" for r in first)
    later = [r for r in rows if r["step"] == "1"]
    assert all(r["action"] == "1" for r in later[:n_cav]) and all(r["action"] == "" for r in later[n_cav:])
    agent = env.step(np.full(n_cav, IDLE))[4]["agent_rewards"]
    assert [float(r["reward"]) for r in later[:n_cav]] == agent.tolist()
    assert {r["lane"] for r in rows} <= {"-".join(map(str, spec.index)) for spec in road.LANES}


def test_rollout_is_the_same_on_both_backends(tmp_path):
    """Same formulas in the same order: the two backends write byte-identical rollouts."""
    for seed in (0, 1):
        a = rollout(make_env("hard", backend="highway"), seed, "random", tmp_path / f"h{seed}.csv")
        b = rollout(make_env("hard", backend="fast"), seed, "random", tmp_path / f"f{seed}.csv")
        assert a.read_bytes() == b.read_bytes()


def test_rollout_rejects_unknown_policy(tmp_path):
    with pytest.raises(ValueError, match="policy"):
        rollout(make_env("easy", backend="highway"), 0, "greedy", tmp_path / "x.csv")


# --- gymnasium ---------------------------------------------------------------------------------------
def test_gym_env_passes_the_checker():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("repro/Merge-v0", mode="easy", backend="highway", render_mode="rgb_array").unwrapped
    assert isinstance(env, MergeGymEnv)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")  # unbounded Box is intended (unclipped)
        check_env(env, skip_render_check=False)
    env.close()


def test_gym_env_padding_and_reward():
    env = gymnasium.make("repro/Merge-v0", mode="hard", backend="highway")
    obs, info = env.reset(seed=0, options={"n_cav": 4})
    assert obs.shape == (6, 5, 5) and obs.dtype == np.float32
    assert info["agents"].tolist() == [True] * 4 + [False] * 2 and info["n_cav"] == 4
    assert not obs[4:].any() and obs[:4, 0, 0].tolist() == [1.0] * 4
    assert info["action_mask"].shape == (6, 5) and info["action_mask"][4:].tolist() == [[0, 1, 0, 0, 0]] * 2
    obs, reward, terminated, truncated, info = env.step(np.array([1, 1, 1, 1, 4, 0]))  # extras ignored
    assert isinstance(reward, float) and reward == info["global_reward"]
    assert reward == pytest.approx(info["agent_rewards"][:4].mean(), rel=1e-12)
    assert info["local_rewards"].shape == info["rewards"].shape == (6,)
    env.close()


def test_render_rgb_frame():
    env = start(cav(BC0, 50, 25), hdv(BC1, 30, 25))
    frame = env.render()
    assert frame.shape == (120, 600, 3) and frame.dtype == np.uint8
    # the CAV at (370, 0), centre of the view, and the HDV at (350, 4) in the pictures' colours (fig01's too)
    assert tuple(frame[45, 300]) == rgb255(CAV_COLOR) and tuple(frame[57, 240]) == rgb255(HDV_COLOR)
    assert getattr(env.vehicles[0], "color", None) is None  # the live vehicles keep their own (none)
    # any backend's vehicle states draw the same picture
    assert (render_state(None, env.vehicle_states())[1] == frame).all()
    env.close()


def test_render_without_mode_returns_none():
    env = start(cav(BC0, 50, 25), render_mode=None)
    assert env.render() is None
