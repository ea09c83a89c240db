"""The scenario's rules pinned on hand-built scenes (reference-code.md §2.4, §3, §4, §5; DECISIONS.md §1).

Rewards, masks and observations are read right after ``reset`` (nothing has moved yet), so every
expected value follows from the placed positions and speeds alone.
"""

import math

import numpy as np
import pytest

from repro.sim import Scene, make_env, road, rules
from repro.sim.scene import cav, hdv

AB0, BC0, BC1, CD0 = ("a", "b", 0), ("b", "c", 0), ("b", "c", 1), ("c", "d", 0)
JK0, KB0 = ("j", "k", 0), ("k", "b", 0)


def start(*vehicles, mode="hard", **config):
    env = make_env(mode, backend="highway", **config)
    obs, info = env.reset(scene=Scene(vehicles))
    return env, obs, info


def lanes_of(env):
    return [road.LANES[c].index for c in env.arrays()[4]]


def headway_cost(d, v):
    return 4 * min(math.log(d / (1.2 * v)), 0.0)


# --- rewards ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(("v", "r_s"), [(5.0, 0.0), (10.0, 0.0), (17.0, 0.35), (25.0, 0.75), (30.0, 1.0),
                                        (33.0, 1.0)])
def test_speed_term_clipped_to_unit_interval(v, r_s):
    _, _, info = start(cav(AB0, 100, v))
    assert info["agent_rewards"][0] == r_s  # alone: no headway cost (60 m cap >= 1.2 v), no merge cost


def test_headway_cost_same_lane_leader():
    _, _, info = start(cav(AB0, 100, 25), hdv(AB0, 120, 25))
    assert info["agent_rewards"][0] == 0.75 + 4 * math.log(20 / (1.2 * 25))
    assert info["agent_rewards"][0] == pytest.approx(0.75 - 1.6218604, abs=1e-6)


def test_headway_never_rewards_and_ignores_vehicles_behind_or_on_other_lanes():
    _, _, info = start(cav(AB0, 100, 25), hdv(AB0, 140, 25), hdv(AB0, 97, 25), hdv(JK0, 105, 25))
    assert info["agent_rewards"][0] == 0.75  # log(40/30) > 0 is clipped to 0


def test_headway_capped_at_60_m():
    v = 55.0  # fast enough that even the 60 m cap costs: log(60/66) < 0
    alone = start(cav(AB0, 100, v))[2]["agent_rewards"][0]
    far = start(cav(AB0, 100, v), hdv(AB0, 170, 25))[2]["agent_rewards"][0]
    near = start(cav(AB0, 100, v), hdv(AB0, 150, 25))[2]["agent_rewards"][0]
    assert alone == far == 1.0 + 4 * math.log(60 / (1.2 * v))
    assert near == 1.0 + 4 * math.log(50 / (1.2 * v))


def test_headway_looks_into_the_next_lane_except_from_the_merge_section():
    # a-b-0 ego sees a leader on its next lane b-c-0
    _, _, info = start(cav(AB0, 300, 25), hdv(BC0, 1, 25))
    assert info["agent_rewards"][0] == 0.75 + headway_cost(21.0, 25.0)
    # b-c-0 ego sees a leader on c-d-0 ...
    _, _, info = start(cav(BC0, 90, 30), hdv(CD0, 5, 25))
    assert info["agent_rewards"][0] == 1.0 + headway_cost(15.0, 30.0)
    # ... but a b-c-1 ego does not (only the merge cost remains); the obstacle is ignored too
    _, _, info = start(cav(BC1, 90, 30), hdv(CD0, 5, 25))
    assert info["agent_rewards"][0] == 1.0 + 4 * -math.exp(-((410 - 420) ** 2) / 1000)


@pytest.mark.parametrize(("s", "r_m"), [(0, -4.5e-5), (50, -0.082), (70, -0.41), (80, -0.67), (90, -0.90),
                                        (100, -1.0)])
def test_merge_cost_on_the_merge_section(s, r_m):
    _, _, info = start(cav(BC1, s, 30))
    x = 320.0 + s
    assert info["agent_rewards"][0] == 1.0 + 4 * -math.exp(-((x - 420.0) ** 2) / 1000.0)
    assert (info["agent_rewards"][0] - 1.0) / 4 == pytest.approx(r_m, rel=0.02)


@pytest.mark.parametrize("lane_s", [(JK0, 200), (KB0, 90), (BC0, 90), (CD0, 5), (AB0, 310)])
def test_no_merge_cost_elsewhere(lane_s):
    _, _, info = start(cav(*lane_s, 30))
    assert info["agent_rewards"][0] == 1.0


def test_collision_cost_and_weights():
    env, _, _ = start(cav(AB0, 100, 25), hdv(AB0, 103, 25), w_s=0.0, w_h=0.0, w_m=0.0)
    _, rewards, terminated, _, info = env.step([rules.IDLE])
    assert info["crashed"].tolist() == [True]
    assert info["agent_rewards"][0] == -200.0
    assert terminated
    env, _, _ = start(cav(AB0, 100, 25), hdv(AB0, 103, 25), w_c=10.0, w_s=0.0, w_h=0.0, w_m=0.0)
    assert env.step([rules.IDLE])[4]["agent_rewards"][0] == -10.0


def test_regional_reward_members():
    """Ego + the CAVs among its 4 neighbour slots (front/rear on its lane group and the adjacent one)."""
    env, _, info = start(
        cav(BC0, 30, 20),   # 0: x 350
        cav(BC0, 60, 22),   # 1: x 380, front of 0
        cav(CD0, 20, 24),   # 2: x 440, in 0's lane group but not its nearest front
        cav(BC1, 20, 26),   # 3: x 340, rear-right of 0
        cav(AB0, 300, 28),  # 4: x 300, behind the HDV, so not in 0's rear slot
        hdv(BC0, 10, 25),   # 5: x 330, rear-left of 0 (an HDV: fills the slot, is not averaged)
    )
    a, local = info["agent_rewards"], info["local_rewards"]
    assert lanes_of(env) == [BC0, BC0, CD0, BC1, AB0, BC0]
    members = {0: [0, 1, 3], 1: [1, 2, 0, 3], 2: [2, 1], 3: [3, 0], 4: [4, 3]}
    for i, m in members.items():
        assert local[i] == pytest.approx(np.mean(a[m]), rel=1e-13, abs=1e-13), i
    assert info["global_reward"] == pytest.approx(np.mean(a), rel=1e-13)


def test_regional_reward_ramp_slots():
    # j-k-0 has no left slots; an a-b-0 ego before x = 220 has no right slots
    _, _, info = start(cav(JK0, 100, 20), cav(AB0, 105, 30))
    assert info["local_rewards"].tolist() == info["agent_rewards"].tolist()
    # k-b-0 looks at a-b-0, and a-b-0 past x = 220 looks at the sine ramp
    _, _, info = start(cav(KB0, 30, 20), cav(AB0, 260, 30))
    a = info["agent_rewards"]
    assert info["local_rewards"].tolist() == [(a[0] + a[1]) / 2, (a[1] + a[0]) / 2]


def test_neighbour_slots_on_arrays():
    x = np.array([350.0, 380.0, 440.0, 340.0, 300.0, 330.0])
    lane = np.array([road.BC0, road.BC0, road.CD0, road.BC1, road.AB0, road.BC0])
    assert rules.neighbour_slots(0, x, lane, 6) == (1, 5, -1, 3)
    assert rules.neighbour_slots(3, x, lane, 6) == (0, 5, -1, -1)
    assert rules.neighbour_slots(4, x, lane, 6) == (5, -1, 3, -1)


# --- masks -----------------------------------------------------------------------------------------
def mask_of(*vehicles):
    return start(*vehicles)[2]["action_mask"]


LL, ID, LR, FA, SL = range(5)


@pytest.mark.parametrize("s", [0.0, 60.0, 103.0])
def test_lane_left_only_on_the_merge_section(s):
    env, _, info = start(cav(BC1, s))
    assert lanes_of(env)[0] == BC1
    assert info["action_mask"][0].tolist() == [True, True, False, True, True]


@pytest.mark.parametrize("lane_s", [(KB0, 99.5), (BC0, 50), (AB0, 300), (JK0, 100), (CD0, 10)])
def test_no_lateral_action_elsewhere(lane_s):
    assert mask_of(cav(*lane_s))[0].tolist() == [False, True, False, True, True]


def test_lane_left_boundaries_of_the_rule():
    row = np.zeros(5, np.bool_)
    for x, valid in [(319.99, False), (320.0, True), (424.9, True), (425.0, False)]:
        rules.action_mask_row(x, 4.0, road.BC1, 3, row)
        assert row[LL] == valid, x
        assert not row[LR]


@pytest.mark.parametrize(("target", "row"), [(30.0, [False, True, False, False, True]),
                                             (25.0, [False, True, False, True, True]),
                                             (10.0, [False, True, False, True, False])])
def test_speed_actions_limited_by_speed_index(target, row):
    assert mask_of(cav(AB0, 100, 25, target))[0].tolist() == row


def test_masks_are_per_vehicle_and_follow_the_last_speed_index():
    env, _, info = start(cav(BC1, 50, 25), cav(AB0, 100, 25, 30.0))
    assert info["action_mask"].tolist() == [[True, True, False, True, True],
                                            [False, True, False, False, True]]
    info = env.step([rules.FASTER, rules.SLOWER])[4]
    # speed index = the index set by FASTER/SLOWER (from the current speed 25 -> 4 and -> 2)
    assert env.arrays()[7].tolist() == [4, 2]
    assert info["action_mask"][0].tolist() == [True, True, False, False, True]
    assert info["action_mask"][1].tolist() == [False, True, False, True, True]


# --- observation ----------------------------------------------------------------------------------
def test_observation_rows():
    env, obs, _ = start(
        cav(AB0, 200, 20),   # ego
        cav(JK0, 190, 22),   # |ds| 10
        hdv(BC0, 59, 25),    # x 379: Euclidean 179 < 180, |ds| 179
        hdv(BC0, 61, 25),    # x 381: 181 m away, not perceived
        hdv(AB0, 230, 25),   # |ds| 30
        hdv(AB0, 120, 26),   # |ds| 80
    )
    assert obs.shape == (2, 5, 5) and obs.dtype == np.float32
    o = obs[0]
    expected = [
        [1, 200 / 150, 0, 20 / 45, 0],               # ego: absolute
        [1, -10 / 150, 10.5 / 12, 2 / 45, 0],        # the others relative, sorted by |ds|
        [1, 30 / 150, 0, 5 / 45, 0],
        [1, -80 / 150, 0, 6 / 45, 0],
        [1, 179 / 150, 0, 5 / 45, 0],
    ]
    np.testing.assert_allclose(o, np.array(expected, np.float32), rtol=1e-6, atol=1e-7)
    # the j-k-0 CAV: the b-c-0 HDVs are more than 180 m away from it (Euclidean), last row empty
    expected = [
        [1, 190 / 150, 10.5 / 12, 22 / 45, 0],
        [1, 10 / 150, -10.5 / 12, -2 / 45, 0],
        [1, 40 / 150, -10.5 / 12, 3 / 45, 0],
        [1, -70 / 150, -10.5 / 12, 4 / 45, 0],
        [0, 0, 0, 0, 0],
    ]
    np.testing.assert_allclose(obs[1], np.array(expected, np.float32), rtol=1e-6, atol=1e-7)


def test_observation_zero_rows_and_no_clipping():
    _, obs, _ = start(cav(CD0, 30, 30), hdv(CD0, 50, 20))
    o = obs[0]
    np.testing.assert_allclose(o[0], [1, 450 / 150, 0, 30 / 45, 0], rtol=1e-6)  # x/150 = 3, unclipped
    np.testing.assert_allclose(o[1], [1, 20 / 150, 0, -10 / 45, 0], rtol=1e-6, atol=1e-7)
    assert not o[2:].any()


# --- collisions ---------------------------------------------------------------------------------------
def collide(x, y, v, h=None, crashed=None):
    n = len(x)
    x, y, v = (np.array(a, np.float64) for a in (x, y, v))
    h = np.zeros(n) if h is None else np.array(h, np.float64)
    crashed = np.zeros(n, np.bool_) if crashed is None else np.array(crashed, np.bool_)
    hit = rules.resolve_collisions(x, y, h, v, crashed, n)
    return v.tolist(), crashed.tolist(), hit


def test_collision_speeds_take_the_smaller_magnitude():
    assert collide([0.0, 4.4], [0.0, 0.0], [20.0, -5.0]) == ([-5.0, -5.0], [True, True], False)
    assert collide([0.0, 4.4], [0.0, 0.0], [3.0, 20.0]) == ([3.0, 3.0], [True, True], False)


def test_collision_boxes_are_scaled_to_90_percent():
    assert collide([0.0, 4.6], [0.0, 0.0], [20.0, 10.0])[1] == [False, False]  # full size would overlap
    assert collide([0.0, 0.0], [0.0, 1.7], [20.0, 10.0])[1] == [True, True]
    assert collide([0.0, 0.0], [0.0, 1.85], [20.0, 10.0])[1] == [False, False]


def test_obstacle_stops_the_vehicle():
    assert collide([417.0], [4.0], [10.0]) == ([0.0], [True], True)
    assert collide([416.0], [4.0], [10.0]) == ([10.0], [False], False)


def test_crashed_vehicle_checks_nothing_more():
    # already crashed at the obstacle: no second obstacle hit, its speed is kept
    assert collide([417.0], [4.0], [7.0], crashed=[True]) == ([7.0], [True], False)
    # but an intact vehicle still collides with it
    assert collide([417.0, 413.0], [4.0, 4.0], [7.0, 20.0], crashed=[True, False]) == \
        ([7.0, 7.0], [True, True], False)


def test_collision_in_the_simulation():
    env, _, _ = start(cav(AB0, 100, 25), cav(JK0, 10, 25), hdv(AB0, 104, 15))
    _, _, terminated, _, info = env.step([rules.IDLE, rules.IDLE])
    x, _, _, v, _, crashed, _, _ = env.arrays()
    assert crashed.tolist() == [True, False, True]
    assert v[0] == v[2] == 15.0  # IDM keeps the HDV at its desired 15 m/s; the CAV takes it
    assert terminated
    assert x[1] == 10.0 + 25.0 * (1 / 15)  # the crash ended the policy step after one sub-step


def test_obstacle_crash_in_the_simulation():
    env, _, _ = start(cav(BC1, 96, 10))
    _, _, terminated, _, info = env.step([rules.IDLE])
    x, _, _, v, _, crashed, _, _ = env.arrays()
    assert crashed.tolist() == [True] and v[0] == 0.0 and terminated
    assert env.obstacle.hit
    assert x[0] == pytest.approx(416.0 + 2 * 10 / 15, abs=1e-9)  # hit in the 2nd sub-step


def test_speed_to_index_rounds_half_to_even():
    speeds = [0.0, 12.4, 12.5, 17.5, 22.5, 27.6, 40.0]
    assert [rules.speed_to_index(v) for v in speeds] == [0, 0, 0, 2, 2, 4, 4]
