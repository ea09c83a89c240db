"""The multiple through-lane scenario (paper §V-G, DECISIONS.md §6): road, spawning, masks, lane-change
cost, observation and the supervisor on two through lanes, with exact outcomes."""

from __future__ import annotations

import numpy as np
import pytest

from repro.envs import make_env
from repro.sim import Scene, make_vec_env, road, road_kernels, rules
from repro.sim.rules import FASTER, IDLE, LANE_LEFT, LANE_RIGHT, SLOWER
from repro.sim.scene import (
    DENSITY_MULTI,
    MAX_CAV_BY_LANES,
    MAX_VEHICLES_BY_LANES,
    cav,
    hdv,
    sample_scene,
    spawn_counts,
)

AB0, AB1, BC0, BC1, BC2 = ("a", "b", 0), ("a", "b", 1), ("b", "c", 0), ("b", "c", 1), ("b", "c", 2)
CD0, CD1, JK, KB = ("c", "d", 0), ("c", "d", 1), ("j", "k", 0), ("k", "b", 0)
TWO = road.ROADS[2]


def code(index):
    return TWO.lane_code(index)


# --- road -----------------------------------------------------------------------------------------------
def test_two_lane_road_geometry():
    lanes = {spec.index: spec for spec in TWO.lanes}
    assert list(lanes) == [AB0, AB1, BC0, BC1, BC2, CD0, CD1, JK, KB]  # highway-env graph order
    for i, y in ((0, 0.0), (1, 4.0)):
        for f, t, x0, x1 in (("a", "b", 0.0, 320.0), ("b", "c", 320.0, 420.0), ("c", "d", 420.0, 520.0)):
            spec = lanes[(f, t, i)]
            assert (spec.start, spec.end, spec.forbidden) == ((x0, y), (x1, y), False)
    assert (lanes[BC2].start, lanes[BC2].end, lanes[BC2].forbidden) == ((320.0, 8.0), (420.0, 8.0), True)
    assert lanes[JK].start == (0.0, 14.5) and lanes[JK].forbidden
    x, y = road_kernels.lane_position(code(KB), 0.0, 0.0), road_kernels.lane_position(code(KB), 100.0, 0.0)
    assert x == pytest.approx((220.0, 14.5)) and y == pytest.approx((320.0, 8.0))
    assert TWO.obstacle == (420.0, 8.0) and TWO.merge_lane == code(BC2)
    assert TWO.main_lanes == tuple(code(i) for i in (AB0, AB1, BC0, BC1, CD0, CD1))
    assert lanes[AB0].line_types == ("continuous", "striped") and lanes[AB1].line_types == ("none", "continuous")
    assert lanes[BC1].line_types == ("none", "striped")


def test_single_lane_tables_are_the_authors_lists():
    """Derived from the geometry, the single-lane relations are exactly reference-code.md §6.3's lists."""
    groups = {road.AB0: {road.AB0, road.BC0}, road.BC0: {road.AB0, road.BC0, road.CD0},
              road.CD0: {road.BC0, road.CD0}, road.JK0: {road.JK0, road.KB0},
              road.KB0: {road.JK0, road.KB0, road.BC1}, road.BC1: {road.KB0, road.BC1}}
    for q, members in groups.items():
        assert set(np.flatnonzero(road.LANE_GROUP[q])) == members
    for x in (100.0, 220.0, 221.0, 330.0):  # the former hand-written slot queries
        expected = {road.AB0: (road.AB0, road.KB0 if x > 220 else -1), road.BC0: (road.BC0, road.BC1),
                    road.CD0: (road.CD0, -1), road.BC1: (road.BC0, road.BC1), road.KB0: (road.AB0, road.KB0),
                    road.JK0: (-1, road.JK0)}
        for lane, q in expected.items():
            assert rules._slot_queries(lane, x) == q
    assert road.ROADS[1].merge_lane == road.BC1 and road.ROADS[1].obstacle == (420.0, 4.0)


def test_two_lane_neighbour_slot_lanes():
    cases = [(AB0, 300.0, (AB0, AB1)), (AB1, 200.0, (AB0, AB1)), (AB1, 221.0, (AB1, KB)), (KB, 230.0, (AB1, KB)),
             (BC0, 330.0, (BC0, BC1)), (BC1, 330.0, (BC1, BC2)), (BC2, 330.0, (BC1, BC2)), (CD1, 430.0, (CD0, CD1)),
             (JK, 100.0, (None, JK))]
    for lane, x, (ql, qr) in cases:
        assert rules._slot_queries(code(lane), x) == (-1 if ql is None else code(ql), code(qr)), lane
    groups = {AB1: {AB1, BC1}, BC1: {AB1, BC1, CD1}, CD1: {BC1, CD1}, BC2: {KB, BC2}, KB: {JK, KB, BC2}}
    for q, members in groups.items():
        assert set(np.flatnonzero(road.LANE_GROUP[code(q)])) == {code(m) for m in members}


def test_two_lane_successors_and_headway_lane():
    x, y = 318.0, 4.0
    assert road_kernels.next_lane(code(AB1), x, y) == code(BC1)
    assert road_kernels.next_lane(code(AB0), x, 0.0) == code(BC0)
    assert road_kernels.next_lane(code(BC1), 418.0, 4.0) == code(CD1)
    assert road_kernels.next_lane(code(BC2), 418.0, 8.0) == code(CD1)
    assert rules._route_next(code(BC2), 418.0, 8.0) == -1  # the merge section looks at no next lane
    assert road_kernels.closest_lane(100.0, 3.9, 0.0, TWO.net) == code(AB1)


# --- spawning -------------------------------------------------------------------------------------------
def test_spawn_counts_split_without_the_n_minus_1_bug():
    assert spawn_counts(8, [6, 6, 6]) == [2, 2, 4]
    assert spawn_counts(5, [6, 6, 6]) == [1, 1, 3]  # the authors' code: 1 + 1 + 2 = 4
    assert spawn_counts(2, [6, 6, 6]) == [0, 0, 2]  # the authors' code: 1
    assert spawn_counts(7, [6, 6, 6]) == [2, 2, 3]
    assert spawn_counts(8, [4, 4, 2]) == [3, 3, 2]  # HDVs beyond the ramp's free points: lane 0, lane 1
    assert spawn_counts(7, [4, 4, 2]) == [3, 2, 2]
    assert spawn_counts(5, [6, 6]) == [2, 3]  # one through lane: n // 2 on main, the rest on the ramp


@pytest.mark.parametrize("mode", ["easy", "medium", "hard"])
def test_sampled_two_lane_scenes_have_the_drawn_counts(mode):
    (c_lo, c_hi), (h_lo, h_hi) = DENSITY_MULTI[mode]
    assert (c_lo, c_hi) == (h_lo, h_hi) == {"easy": (2, 4), "medium": (4, 6), "hard": (6, 8)}[mode]
    seen = set()
    for seed in range(80):
        rng = np.random.default_rng(seed)
        n_given = c_lo + seed % (c_hi - c_lo + 1)
        scene = sample_scene(rng, mode, n_cav=n_given, lanes=2)
        kinds = [v.kind for v in scene.vehicles]
        n, m = kinds.count("cav"), kinds.count("hdv")
        assert n == n_given and h_lo <= m <= h_hi
        seen.add((n, m))
        lanes = [(v.kind, v.lane) for v in scene.vehicles]
        cav_split = [lanes.count(("cav", lane)) for lane in (AB0, AB1, JK)]
        assert cav_split == [n // 3, n // 3, n - 2 * (n // 3)]
        hdv_split = [lanes.count(("hdv", lane)) for lane in (AB0, AB1, JK)]
        assert hdv_split == spawn_counts(m, [6 - cav_split[0], 6 - cav_split[1], 6 - cav_split[2]])
        for lane in (AB0, AB1, JK):  # distinct spawn points per lane
            s = sorted(round(v.s) for v in scene.vehicles if v.lane == lane)
            assert all(b - a >= 37 for a, b in zip(s, s[1:], strict=False))
    assert len(seen) >= 6
    assert MAX_CAV_BY_LANES[2][mode] == c_hi and MAX_VEHICLES_BY_LANES[2][mode] == 2 * c_hi


def test_draw_order_per_spawn_lane():
    """Counts, then per kind the points of lane 0, lane 1, the ramp, then speeds and position noise."""
    rng = np.random.default_rng(4)
    scene = sample_scene(rng, "medium", lanes=2)
    r = np.random.default_rng(4)
    n = int(r.choice(np.arange(4, 7)))
    m = int(r.choice(np.arange(4, 7)))
    pts = [np.array([10.0, 50, 90, 130, 170, 210]), np.array([5.0, 45, 85, 125, 165, 205]),
           np.array([5.0, 45, 85, 125, 165, 205])]
    placed = []
    for kind, c in (("cav", n), ("hdv", m)):
        chosen = [r.choice(pts[g], k, replace=False) for g, k in enumerate(spawn_counts(c, [len(p) for p in pts]))]
        for g, lane in enumerate((AB0, AB1, JK)):
            placed += [(kind, lane, s) for s in chosen[g]]
            pts[g] = pts[g][~np.isin(pts[g], chosen[g])]
    speeds, noise = r.random(n + m) * 2 + 25, r.random(n + m) * 3 - 1.5
    assert [(v.kind, v.lane, v.s, v.speed) for v in scene.vehicles] == \
        [(k, lane, float(s + noise[i]), float(speeds[i])) for i, (k, lane, s) in enumerate(placed)]


def test_lanes_are_checked():
    with pytest.raises(ValueError, match="lanes must be 1 or 2"):
        make_env("easy", lanes=3)
    with pytest.raises(ValueError, match="not on the 1-through-lane road"):
        make_env("easy").reset(scene=Scene([cav(AB1, 10.0)]))


# --- masks, observation ---------------------------------------------------------------------------------
def test_masks_on_two_through_lanes():
    scene = Scene([cav(AB0, 100.0), cav(AB1, 100.0 + 40), cav(BC1, 10.0), cav(BC2, 20.0), cav(CD0, 30.0),
                   cav(CD1, 60.0), cav(KB, 50.0), cav(JK, 50.0)])
    env = make_env("hard", lanes=2)
    _, info = env.reset(scene=scene)
    m = info["action_mask"]
    #                      LEFT   IDLE  RIGHT  FASTER SLOWER
    assert m[0].tolist() == [False, True, True, True, True]  # lane 0: right to lane 1, not left
    assert m[1].tolist() == [True, True, False, True, True]  # lane 1: left to lane 0; the ramp is forbidden
    assert m[2].tolist() == [True, True, False, True, True]  # b-c-1: never into the merge section b-c-2
    assert m[3].tolist() == [True, True, False, True, True]  # the merge section: left into b-c-1
    assert m[4].tolist() == [False, True, True, True, True]
    assert m[5].tolist() == [True, True, False, True, True]
    assert m[6].tolist() == m[7].tolist() == [False, True, False, True, True]  # on the ramp: no lane change


def test_observation_has_8_rows_sorted_by_distance():
    xs = [100.0, 103.0, 90.0, 130.0, 60.0, 150.0, 40.0, 175.0, 20.0, 200.0]
    lanes = [AB0, AB1, AB0, AB1, AB0, AB1, AB0, AB1, AB0, AB1]
    scene = Scene([cav(lanes[0], xs[0], 25.0)]
                  + [hdv(lane, x, 24.0) for lane, x in zip(lanes[1:], xs[1:], strict=True)])
    env = make_env("hard", lanes=2)
    obs, _ = env.reset(scene=scene)
    assert obs.shape == (1, 8, 5) and obs.dtype == np.float32
    o = obs[0]
    np.testing.assert_allclose(o[0], [1, 100 / 150, 0, 25 / 45, 0], atol=1e-6)
    order = [1, 2, 3, 4, 5, 6, 7]  # |dx| 3, 10, 30, 40, 50, 60, 75 (80 and 100 are not among the 7)
    for row, j in enumerate(order, start=1):
        dy = (4.0 if lanes[j] == AB1 else 0.0)
        np.testing.assert_allclose(o[row], [1, (xs[j] - 100) / 150, dy / 12, -1 / 45, 0], atol=1e-6)
    vec = make_vec_env(2, "hard", lanes=2)
    vobs, info = vec.reset(seed=0)
    assert vobs.shape == (2, 8, 8, 5) and info["action_mask"].shape == (2, 8, 5)


# --- lane-change cost r_l -------------------------------------------------------------------------------
def _rewards(w_l, actions, lanes=2, scene=None):
    env = make_env("easy", lanes=lanes, w_l=w_l)
    env.reset(scene=scene)
    return env.step(actions)[4]


def test_lane_change_cost_in_every_reward():
    scene = Scene([cav(AB0, 100.0), cav(AB1, 110.0), cav(AB0, 250.0), hdv(AB1, 30.0)])
    actions = [LANE_RIGHT, LANE_RIGHT, IDLE]  # valid, invalid (no lane right of lane 1), none
    with_cost, without = _rewards(2.0, actions, scene=scene), _rewards(0.0, actions, scene=scene)
    np.testing.assert_array_equal(with_cost["agent_rewards"] - without["agent_rewards"], [-2.0, 0.0, 0.0])
    assert with_cost["global_reward"] - without["global_reward"] == pytest.approx(-2.0 / 3, abs=1e-12)
    # regional: CAVs 0 and 1 are each other's slot neighbours, CAV 2 (150 m ahead on lane 0) too: slots
    # reach any distance; all three share the cost through their means
    np.testing.assert_allclose(with_cost["local_rewards"] - without["local_rewards"], [-2 / 3, -2 / 3, -2 / 3],
                               atol=1e-12)
    half = _rewards(0.5, actions, scene=scene)
    np.testing.assert_allclose(half["agent_rewards"] - without["agent_rewards"], [-0.5, 0, 0], atol=1e-12)


def test_lane_change_cost_defaults():
    assert make_env("easy", lanes=2).weights.w_l == 2.0
    assert make_env("easy").weights.w_l == 0.0
    # an explicit w_l also prices the single-lane merge (LANE_LEFT from b-c-1)
    scene = Scene([cav(("b", "c", 1), 20.0)])
    diff = _rewards(3.0, [LANE_LEFT], 1, scene)["agent_rewards"] - _rewards(0.0, [LANE_LEFT], 1, scene)["agent_rewards"]
    np.testing.assert_array_equal(diff, [-3.0])
    assert rules.lane_changes(np.array([LANE_LEFT, LANE_RIGHT, FASTER, SLOWER]),
                              np.array([[True, True, True, True, True]] * 3 + [[False] * 5]), 4).tolist() == \
        [True, True, False, False]


def test_vec_env_lane_change_cost_matches_the_env():
    vec = make_vec_env(1, "medium", lanes=2)
    vec.reset(seed=3)
    env = make_env("medium", lanes=2)
    env.reset(seed=np.random.SeedSequence([3, 0, 0]))
    rng = np.random.default_rng(0)
    for _ in range(30):
        mask = vec.mask[0, :env.n_cav]
        a = np.array([rng.choice(np.flatnonzero(r)) for r in mask])
        padded = np.full((1, vec.max_cav), IDLE)
        padded[0, :env.n_cav] = a
        _, rew, done, info = vec.step(padded)
        _, rew_e, term, _, info_e = env.step(a)
        np.testing.assert_array_equal(info["agent_rewards"][0, :env.n_cav], info_e["agent_rewards"])
        if done[0]:
            break


# --- the supervisor on two through lanes ----------------------------------------------------------------
def test_supervisor_replaces_a_lane_change_into_a_vehicle_alongside():
    scene = Scene([cav(AB0, 100.0), cav(AB1, 140.0), hdv(AB1, 101.0)])
    env = make_env("easy", lanes=2, tn=3, seed=0)
    env.reset(scene=scene)
    executed, info = env.supervisor.supervise(env, np.array([LANE_RIGHT, IDLE]), report=True)
    rep = info["supervisor_report"]
    assert executed.tolist() == [IDLE, IDLE] and rep.conflict == [9, None]
    assert rep.candidate_conflict[0].tolist() == [-2, -1, 9, -1, -1]  # LEFT invalid; IDLE/FASTER/SLOWER safe
    np.testing.assert_array_equal(rep.margins[0, [IDLE, FASTER, SLOWER]], [60.0, 60.0, 60.0])  # ties: IDLE
    _, _, _, _, step = env.step([LANE_RIGHT, IDLE])
    assert step["executed_actions"].tolist() == [IDLE, IDLE]
    np.testing.assert_array_equal(step["agent_rewards"], [0.75, 0.75])  # the replaced change costs nothing


def test_lane_change_margin_sees_the_target_lane():
    """Past x = 220 the slots of an a-b-1 ego look at the ramp; a LANE_LEFT's margin still counts the
    vehicles on a-b-0, the lane it changes to (DECISIONS.md §4: current and target lanes)."""
    scene = Scene([cav(AB1, 240.0), hdv(AB0, 241.5), hdv(JK, 40.0)])
    env = make_env("easy", lanes=2, tn=3, seed=1)
    env.reset(scene=scene)
    executed, info = env.supervisor.supervise(env, np.array([LANE_LEFT]), report=True)
    rep = info["supervisor_report"]
    assert rep.conflict[0] is not None and executed[0] != LANE_LEFT
    assert rep.margins[0, LANE_LEFT] < 2.0  # |dx| to the HDV on a-b-0 (the ramp HDV is 200 m behind)
    assert rep.margins[0, IDLE] == 60.0


def test_lane_change_margin_rule_on_a_state():
    from repro.safety.supervisor import safety_margin
    from repro.sim import dynamics as dyn

    env = make_env("easy", lanes=2)
    env.reset(scene=Scene([cav(AB1, 240.0), hdv(AB0, 241.5), hdv(JK, 40.0)]))
    st = env.traffic_state().clone()
    assert safety_margin(st.f, st.k, st.n, 0, True) == 60.0  # the slots: own lane and the ramp (200 m back)
    dyn.apply_meta_action(st.f, st.k, 0, LANE_LEFT)  # target lane a-b-0
    assert st.k[dyn.TLANE, 0] == code(AB0)
    assert safety_margin(st.f, st.k, st.n, 0, True) == pytest.approx(1.5)
    assert safety_margin(st.f, st.k, st.n, 0, False) == 60.0  # headway: nothing ahead on a-b-1
