"""Scene sampling (reference-code.md §1.2, DECISIONS.md §1): counts, split, spawn points, noise, seeding."""

import numpy as np
import pytest

from repro.sim.scene import (
    DENSITY,
    MAIN_LANE,
    MAIN_SPAWN,
    MAX_CAV,
    MAX_VEHICLES,
    MODES,
    RAMP_LANE,
    RAMP_SPAWN,
    Scene,
    VehicleSpec,
    sample_scene,
)

N_SEEDS = 300


def _spawn_point(spec):
    points = MAIN_SPAWN if spec.lane == MAIN_LANE else RAMP_SPAWN
    k = int(np.argmin(np.abs(points - spec.s)))
    return spec.lane, float(points[k]), spec.s - points[k]


@pytest.mark.parametrize("mode", MODES)
def test_counts_split_and_spawn_points(mode):
    (c_lo, c_hi), (h_lo, h_hi) = DENSITY[mode]
    seen_cav, seen_hdv = set(), set()
    for seed in range(N_SEEDS):
        scene = sample_scene(np.random.default_rng(seed), mode)
        n, m = scene.n_cav, scene.n_hdv
        seen_cav.add(n)
        seen_hdv.add(m)
        cavs, hdvs = scene.vehicles[:n], scene.vehicles[n:]
        assert all(v.kind == "cav" for v in cavs) and all(v.kind == "hdv" for v in hdvs)
        # floor(n/2) on the main road first, the rest on the ramp; the same for the HDVs
        assert [v.lane for v in cavs] == [MAIN_LANE] * (n // 2) + [RAMP_LANE] * (n - n // 2)
        assert [v.lane for v in hdvs] == [MAIN_LANE] * (m // 2) + [RAMP_LANE] * (m - m // 2)
        points = [_spawn_point(v) for v in scene.vehicles]
        assert len({(lane, p) for lane, p, _ in points}) == n + m  # no two vehicles on one spawn point
        assert all(-1.5 <= noise < 1.5 for _, _, noise in points)
        assert all(25.0 <= v.speed < 27.0 for v in scene.vehicles)
        assert all(v.target_speed is None for v in scene.vehicles)
    assert seen_cav == set(range(c_lo, c_hi + 1))
    assert seen_hdv == set(range(h_lo, h_hi + 1))


def test_mode_tables():
    assert DENSITY == {"easy": ((1, 3), (1, 3)), "medium": ((2, 4), (2, 4)), "hard": ((4, 6), (3, 5))}
    assert MAX_CAV == {"easy": 3, "medium": 4, "hard": 6}
    assert MAX_VEHICLES == {"easy": 6, "medium": 8, "hard": 11}
    assert MAIN_SPAWN.tolist() == [10, 50, 90, 130, 170, 210]
    assert RAMP_SPAWN.tolist() == [5, 45, 85, 125, 165, 205]


@pytest.mark.parametrize("n_cav", [1, 2, 3, 4, 5, 6])
def test_fixed_cav_count(n_cav):
    for seed in range(20):
        scene = sample_scene(np.random.default_rng(seed), "hard", n_cav=n_cav)
        assert scene.n_cav == n_cav
        assert 3 <= scene.n_hdv <= 5


def test_seeding_is_deterministic_and_seed_dependent():
    a = sample_scene(np.random.default_rng(7), "hard")
    b = sample_scene(np.random.default_rng(7), "hard")
    c = sample_scene(np.random.default_rng(8), "hard")
    assert a == b
    assert a != c


def test_draw_order_pinned():
    """The documented draw order (count, count, 4 point draws, speeds, noise) on a Generator."""
    rng = np.random.default_rng(123)
    n = int(rng.choice(np.arange(1, 4)))
    m = int(rng.choice(np.arange(1, 4)))
    main, ramp = MAIN_SPAWN.copy(), RAMP_SPAWN.copy()
    cm = rng.choice(main, n // 2, replace=False)
    cr = rng.choice(ramp, n - n // 2, replace=False)
    main, ramp = main[~np.isin(main, cm)], ramp[~np.isin(ramp, cr)]
    hm = rng.choice(main, m // 2, replace=False)
    hr = rng.choice(ramp, m - m // 2, replace=False)
    speeds = rng.random(n + m) * 2 + 25
    noise = rng.random(n + m) * 3 - 1.5
    s = np.concatenate([cm, cr, hm, hr]) + noise
    scene = sample_scene(np.random.default_rng(123), "easy")
    assert [v.s for v in scene.vehicles] == s.tolist()
    assert [v.speed for v in scene.vehicles] == speeds.tolist()


def test_scene_validation():
    cav = VehicleSpec("cav", MAIN_LANE, 10.0, 25.0)
    hdv = VehicleSpec("hdv", RAMP_LANE, 10.0, 25.0)
    assert Scene([cav, hdv]).n_cav == 1
    with pytest.raises(ValueError, match="CAVs first"):
        Scene([hdv, cav])
    with pytest.raises(ValueError, match="at least one CAV"):
        Scene([hdv])
    with pytest.raises(ValueError, match="kind"):
        VehicleSpec("bus", MAIN_LANE, 0.0, 1.0)
    with pytest.raises(ValueError, match="unknown lane"):
        VehicleSpec("cav", ("x", "y", 0), 0.0, 1.0)
