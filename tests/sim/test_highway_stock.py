"""The stock highway-env reference (repro.sim.highway_stock) runs the fast backend's scenario.

highway-env's own numpy code paths and its pandas ``KinematicObservation`` agree with the fast backend
to round-off (numpy ``dot`` / ``linalg.norm`` vs scalar libm formulas): positions, headings, speeds and
observations within 1e-6, lanes, crash flags, masks equal, rewards within 1e-9.
"""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.envs.common.observation import KinematicObservation
from highway_env.road.lane import SineLane, StraightLane
from highway_env.road.road import Road

from repro.sim import make_env, road, rules
from repro.sim.highway_stock import StockCAV, StockHDV, StockHighwayMergeEnv

POS_TOL, REW_TOL = 1e-6, 1e-9
MAX_STEPS = 40  # "short" episodes: the stock observation costs ~6 ms per agent


def test_stock_code_paths_and_configuration():
    env = StockHighwayMergeEnv("hard")
    env.reset(seed=0)
    lanes = env.network.lanes_list()
    assert [type(lane) for lane in lanes] == [SineLane if s.kind == road.SINE else StraightLane for s in road.LANES]
    assert all(lane.speed_limit is None for lane in lanes)
    assert type(env.road).neighbour_vehicles is Road.neighbour_vehicles
    assert {type(v) for v in env.cavs} == {StockCAV} and {type(v) for v in env.hdvs} == {StockHDV}
    obs_type = env.observation_type
    assert type(obs_type) is KinematicObservation
    assert obs_type.features == ["presence", "x", "y", "vx", "vy"] and obs_type.vehicles_count == 5
    assert not obs_type.clip and obs_type.see_behind and not obs_type.absolute and not obs_type.include_obstacles
    assert obs_type.features_range == {"x": [-150.0, 150.0], "y": [-12.0, 12.0], "vx": [-45.0, 45.0],
                                       "vy": [-45.0, 45.0]}
    assert env._host.PERCEPTION_DISTANCE == rules.PERCEPTION_DISTANCE == 180.0


@pytest.mark.parametrize("mode, seed", [("easy", 3), ("medium", 4), ("hard", 5)])
def test_stock_matches_fast_backend(mode, seed):
    stock, fast = StockHighwayMergeEnv(mode), make_env(mode, backend="fast")
    obs_s, info_s = stock.reset(seed=seed)
    obs_f, info_f = fast.reset(seed=seed)
    np.testing.assert_allclose(obs_s, obs_f, rtol=0, atol=POS_TOL)
    for t in range(MAX_STEPS):
        idle = np.full(stock.n_cav, rules.IDLE)
        obs_s, rew_s, term_s, _, info_s = stock.step(idle)
        obs_f, rew_f, term_f, _, info_f = fast.step(idle)
        where = f"{mode}/seed={seed} step {t + 1}"
        assert obs_s.dtype == np.float32 and obs_s.shape == obs_f.shape, where
        np.testing.assert_allclose(obs_s, obs_f, rtol=0, atol=POS_TOL, err_msg=where)
        for a, b in zip(stock.vehicle_states(), fast.vehicle_states(), strict=True):
            assert (a["kind"], a["lane"], a["crashed"]) == (b["kind"], b["lane"], b["crashed"]), where
            for key in ("x", "y", "heading", "speed"):
                assert abs(a[key] - b[key]) <= POS_TOL, f"{where}: {key} {a[key]!r} vs {b[key]!r}"
        np.testing.assert_array_equal(info_s["action_mask"], info_f["action_mask"], err_msg=where)
        np.testing.assert_allclose(rew_s, rew_f, rtol=0, atol=REW_TOL, err_msg=where)
        assert abs(info_s["global_reward"] - info_f["global_reward"]) <= REW_TOL, where
        assert term_s == term_f, where
        if term_s:
            break
