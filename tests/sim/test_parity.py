"""Parity: the fast backend is the highway-env backend, step for step.

At every policy step every vehicle's x, y, heading and speed agree within 1e-6, lanes and crash flags
are equal, observations and masks are equal, rewards agree within 1e-9.  A subset runs by default;
the full set (>= 200 seeded episodes across the densities and three action streams, >= 50 hand-built
scenes) is marked ``slow`` (``tox -e slow``, and in CI).  The same for the two through-lane road
(``lanes=2``, paper §V-G): seeded episodes with lane-changing action streams, hand-built scenes of its
own events (HDV lane changes between the through lanes, CAV lane changes, merges from b-c-2), with and
without the safety supervisor.
"""

from __future__ import annotations

import numpy as np
import pytest

from repro.envs import make_env
from repro.sim import Scene, VehicleSpec
from repro.sim.rules import FASTER, IDLE, LANE_LEFT, LANE_RIGHT, N_ACTIONS, SLOWER

POS_TOL, REW_TOL = 1e-6, 1e-9
STREAMS = ("idle", "scripted", "random")
MULTI_STREAMS = ("idle", "weave", "random")
MODES = ("easy", "medium", "hard")


def _policy(stream: str, seed: int):
    """Action stream as a function of (step, mask); identical on both backends as long as masks are."""
    rng = np.random.default_rng([seed, 7])

    def act(step: int, mask: np.ndarray) -> np.ndarray:
        if stream == "idle":
            return np.full(len(mask), IDLE)
        if stream == "scripted":
            # a fixed, mask-independent schedule: speed changes, then merges (invalid ones are no-ops)
            plan = (FASTER, IDLE, SLOWER, IDLE, LANE_LEFT, IDLE, FASTER, FASTER, LANE_LEFT, SLOWER)
            return np.array([plan[(step + 3 * i) % len(plan)] for i in range(len(mask))])
        if stream == "weave":
            # two through lanes: lane changes both ways, mask-independent (invalid ones are no-ops)
            plan = (LANE_RIGHT, IDLE, FASTER, IDLE, LANE_LEFT, SLOWER, IDLE, LANE_LEFT, FASTER, LANE_RIGHT, IDLE)
            return np.array([plan[(step + 4 * i) % len(plan)] for i in range(len(mask))])
        return np.array([rng.choice(np.flatnonzero(row)) for row in mask])

    return act


def assert_same_step(fast, highway, out_f, out_h, where: str) -> None:
    obs_f, rew_f, term_f, _, info_f = out_f
    obs_h, rew_h, term_h, _, info_h = out_h
    for a, b in zip(fast.vehicle_states(), highway.vehicle_states(), strict=True):
        assert a["kind"] == b["kind"], where
        assert a["lane"] == b["lane"], f"{where}: lane {a['lane']} vs {b['lane']}"
        assert a["crashed"] == b["crashed"], f"{where}: crashed"
        for key in ("x", "y", "heading", "speed"):
            assert abs(a[key] - b[key]) <= POS_TOL, f"{where}: {key} {a[key]!r} vs {b[key]!r}"
    np.testing.assert_allclose(obs_f, obs_h, rtol=0, atol=POS_TOL, err_msg=where)
    np.testing.assert_array_equal(info_f["action_mask"], info_h["action_mask"], err_msg=where)
    np.testing.assert_allclose(rew_f, rew_h, rtol=0, atol=REW_TOL, err_msg=where)
    for key in ("executed_actions", "proposed_actions"):
        if key in info_f or key in info_h:
            np.testing.assert_array_equal(info_f[key], info_h[key], err_msg=f"{where}: {key}")
    np.testing.assert_allclose(info_f["agent_rewards"], info_h["agent_rewards"], rtol=0, atol=REW_TOL,
                               err_msg=where)
    assert abs(info_f["global_reward"] - info_h["global_reward"]) <= REW_TOL, where
    assert term_f == term_h, where


def run_pair(mode: str, stream: str, seed: int | None = None, scene: Scene | None = None,
             max_steps: int = 100, lanes: int = 1, tn: int | None = None) -> int:
    fast = make_env(mode, backend="fast", lanes=lanes, tn=tn)
    highway = make_env(mode, backend="highway", lanes=lanes, tn=tn)
    obs_f, info_f = fast.reset(seed=seed, scene=scene)
    obs_h, info_h = highway.reset(seed=seed, scene=scene)
    where = f"{mode}/{stream}/seed={seed}/lanes={lanes}/tn={tn} reset"
    assert_same_step(fast, highway, (obs_f, info_f["local_rewards"], False, False, info_f),
                     (obs_h, info_h["local_rewards"], False, False, info_h), where)
    act = _policy(stream, 0 if seed is None else seed)
    for t in range(max_steps):
        a = act(t, info_f["action_mask"])
        out_f, out_h = fast.step(a), highway.step(a)
        assert_same_step(fast, highway, out_f, out_h, f"{where[:-6]} step {t + 1}")
        info_f = out_f[4]
        if out_f[2]:
            break
    if seed is not None:  # the supervisor drew the same randoms on both
        assert fast.rng.bit_generator.state == highway.rng.bit_generator.state, where
    return t + 1


# --- hand-built scenes ------------------------------------------------------------------------------
def hand_built_scenes() -> list[tuple[str, str, Scene]]:
    main, ramp, merge, bc0, cd0 = ("a", "b", 0), ("j", "k", 0), ("b", "c", 1), ("b", "c", 0), ("c", "d", 0)
    kb = ("k", "b", 0)
    cav, hdv = (lambda lane, s, v, t=None: VehicleSpec("cav", lane, s, v, t)), \
        (lambda lane, s, v, t=None: VehicleSpec("hdv", lane, s, v, t))
    scenes = []
    for k in range(8):  # ramp CAVs merging (scripted LANE_LEFT) among main-road traffic
        scenes.append(("ramp merge", "scripted", Scene([cav(merge, 5.0 + 9 * k, 24.0 + k % 3),
                                                        hdv(bc0, 2.0 + 7 * k, 25.0 + 0.3 * k)])))
    for k in range(8):  # HDVs on the ramp: they merge by MOBIL (or stop at the obstacle)
        scenes.append(("hdv mobil", "idle", Scene([cav(main, 150.0 + 5 * k, 25.0),
                                                   hdv(kb, 40.0 + 6 * k, 25.0 + 0.2 * k),
                                                   hdv(main, 200.0 + 11 * k, 26.0)])))
    for k in range(8):  # ramp CAVs that never merge hit the obstacle
        scenes.append(("obstacle", "idle", Scene([cav(merge, 10.0 * k, 20.0 + k)])))
    for k in range(8):  # CAV-CAV rear-end: a fast CAV behind a slow one
        scenes.append(("cav-cav", "idle", Scene([cav(main, 100.0, 30.0, 30.0), cav(main, 112.0 + k, 10.0, 10.0),
                                                 hdv(ramp, 50.0, 25.0)])))
    for k in range(8):  # CAV-HDV: CAV forced faster into an HDV leader
        scenes.append(("cav-hdv", "scripted", Scene([cav(bc0, 10.0 + k, 28.0, 30.0),
                                                     hdv(bc0, 25.0 + 2 * k, 12.0, 12.0)])))
    for k in range(6):  # vehicles past the road end at x = 520
        scenes.append(("past 520", "scripted", Scene([cav(cd0, 80.0 + 3 * k, 27.0), cav(main, 300.0, 25.0),
                                                      hdv(cd0, 95.0 + 3 * k, 25.0)])))
    for k in range(6):  # dense mixed scenes near the merge
        scenes.append(("dense", "random", Scene([cav(merge, 20.0 + k, 25.0), cav(bc0, 15.0 + 2 * k, 25.0),
                                                 cav(kb, 60.0, 25.0), hdv(bc0, 40.0 + k, 24.0),
                                                 hdv(merge, 50.0 + 2 * k, 26.0), hdv(main, 300.0, 25.0)])))
    return scenes


SCENES = hand_built_scenes()


def test_enough_cases_declared():
    assert len(SCENES) >= 50
    assert len(MODES) * len(STREAMS) * 23 >= 200  # the slow seeded set below


@pytest.mark.parametrize("lanes", [1, 2])
@pytest.mark.parametrize("mode", MODES)
def test_same_seed_same_initial_scene(mode, lanes):
    for seed in range(5):
        fast, highway = make_env(mode, backend="fast", lanes=lanes), make_env(mode, backend="highway", lanes=lanes)
        fast.reset(seed=seed)
        highway.reset(seed=seed)
        assert fast.vehicle_states() == highway.vehicle_states()


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("stream", STREAMS)
def test_parity_seeded_subset(mode, stream):
    run_pair(mode, stream, seed=11)


@pytest.mark.parametrize("case", range(0, len(SCENES), 7))
def test_parity_hand_built_subset(case):
    label, stream, scene = SCENES[case]
    run_pair("hard", stream, scene=scene)


def test_hand_built_scenes_reach_their_events():
    """The hand-built families really contain what their names say (so parity covers those paths)."""
    seen = {}
    for label, stream, scene in SCENES:
        env = make_env("hard", backend="fast")
        _, info = env.reset(scene=scene)
        act = _policy(stream, 0)
        crashed_hdv = merged_hdv = past_end = False
        for t in range(100):
            _, _, done, _, info = env.step(act(t, info["action_mask"]))
            states = env.vehicle_states()
            past_end |= any(s["x"] > 520 for s in states)
            merged_hdv |= any(s["kind"] == "hdv" and s["lane"] in (("b", "c", 0), ("c", "d", 0))
                              and scene.vehicles[i].lane in (("k", "b", 0), ("b", "c", 1))
                              for i, s in enumerate(states))
            crashed_hdv |= any(s["crashed"] for s in states)
            if done:
                break
        seen.setdefault(label, []).append((bool(info["crashed"].any()), merged_hdv, past_end, crashed_hdv))
    assert all(c for c, *_ in seen["obstacle"])
    assert any(m for _, m, _, _ in seen["hdv mobil"])
    assert all(c for c, *_ in seen["cav-cav"])
    assert any(c for c, *_ in seen["cav-hdv"])
    assert all(p for _, _, p, _ in seen["past 520"])


@pytest.mark.slow
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("stream", STREAMS)
def test_parity_seeded_full(mode, stream):
    for seed in range(100, 123):  # 23 seeds x 3 modes x 3 streams = 207 episodes
        run_pair(mode, stream, seed=seed)


@pytest.mark.slow
def test_parity_hand_built_full():
    for _label, stream, scene in SCENES:
        run_pair("hard", stream, scene=scene)


def test_actions_out_of_range_rejected():
    env = make_env("easy", backend="fast")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="actions must be in"):
        env.step(np.full(env.n_cav, N_ACTIONS))


# --- two through lanes (paper §V-G) -------------------------------------------------------------------
def multi_lane_scenes() -> list[tuple[str, str, Scene]]:
    ab0, ab1, bc0, bc1, bc2 = ("a", "b", 0), ("a", "b", 1), ("b", "c", 0), ("b", "c", 1), ("b", "c", 2)
    cd0, cd1, kb, jk = ("c", "d", 0), ("c", "d", 1), ("k", "b", 0), ("j", "k", 0)
    cav, hdv = (lambda lane, s, v, t=None: VehicleSpec("cav", lane, s, v, t)), \
        (lambda lane, s, v, t=None: VehicleSpec("hdv", lane, s, v, t))
    scenes = []
    for k in range(6):  # a fast HDV behind a slow one on lane 0 overtakes on lane 1 (MOBIL), and back
        scenes.append(("hdv overtakes", "idle", Scene([cav(ab1, 10.0 + 4 * k, 25.0),
                                                       hdv(ab0, 100.0 + 3 * k, 28.0, 30.0),
                                                       hdv(ab0, 125.0 + 2 * k, 15.0, 15.0 + k)])))
    for k in range(6):  # CAVs weaving between the through lanes among HDVs
        scenes.append(("cav weave", "weave", Scene([cav(ab0, 60.0 + 5 * k, 25.0), cav(ab1, 40.0 + 3 * k, 26.0),
                                                    hdv(ab1, 75.0 + 4 * k, 24.0), hdv(ab0, 30.0, 27.0)])))
    for k in range(6):  # ramp CAVs merging from b-c-2 into b-c-1 beside lane-1 traffic
        scenes.append(("ramp merge", "scripted", Scene([cav(bc2, 5.0 + 9 * k, 24.0 + k % 3),
                                                        hdv(bc1, 2.0 + 7 * k, 25.0 + 0.3 * k),
                                                        hdv(bc0, 10.0 + 5 * k, 26.0)])))
    for k in range(6):  # ramp HDVs merge by MOBIL (or stop at the obstacle at (420, 8))
        scenes.append(("hdv merge", "idle", Scene([cav(ab1, 150.0 + 5 * k, 25.0), hdv(kb, 40.0 + 6 * k, 25.0),
                                                   hdv(ab1, 200.0 + 11 * k, 26.0), hdv(jk, 150.0, 25.0)])))
    for k in range(4):  # ramp CAVs that never merge hit the obstacle
        scenes.append(("obstacle", "idle", Scene([cav(bc2, 10.0 * k, 20.0 + k)])))
    for k in range(4):  # a lane change into a CAV alongside: side collision
        scenes.append(("side crash", "weave", Scene([cav(ab0, 100.0, 25.0), cav(ab1, 100.5 + k, 25.0),
                                                     hdv(ab0, 150.0, 25.0)])))
    for k in range(4):  # past the road end, both lanes
        scenes.append(("past 520", "weave", Scene([cav(cd0, 80.0 + 3 * k, 27.0), cav(cd1, 90.0, 25.0),
                                                   hdv(cd1, 95.0 + 3 * k, 25.0), hdv(cd0, 99.0, 24.0)])))
    return scenes


MULTI_SCENES = multi_lane_scenes()


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("stream", MULTI_STREAMS)
def test_multi_lane_parity_seeded_subset(mode, stream):
    run_pair(mode, stream, seed=11, lanes=2)


@pytest.mark.parametrize("mode", MODES)
def test_multi_lane_parity_with_supervisor(mode):
    run_pair(mode, "random", seed=5, lanes=2, tn=8)


@pytest.mark.parametrize("case", range(0, len(MULTI_SCENES), 4))
def test_multi_lane_parity_hand_built_subset(case):
    label, stream, scene = MULTI_SCENES[case]
    run_pair("hard", stream, scene=scene, lanes=2)


def test_multi_lane_scenes_reach_their_events():
    """The hand-built two-lane families contain what their names say."""
    seen = {}
    for label, stream, scene in MULTI_SCENES:
        env = make_env("hard", backend="fast", lanes=2)
        _, info = env.reset(scene=scene)
        act = _policy(stream, 0)
        changed_hdv = merged = past_end = cav_changed = False
        for t in range(100):
            _, _, done, _, info = env.step(act(t, info["action_mask"]))
            states = env.vehicle_states()
            for i, st in enumerate(states):
                start = scene.vehicles[i].lane
                if st["lane"][0] == start[0] and st["lane"][2] != start[2]:
                    changed_hdv |= st["kind"] == "hdv"
                    cav_changed |= st["kind"] == "cav"
                merged |= start in (("k", "b", 0), ("b", "c", 2)) and st["lane"] in (("b", "c", 1), ("c", "d", 1))
            past_end |= any(s["x"] > 520 for s in states)
            if done:
                break
        seen.setdefault(label, []).append((bool(info["crashed"].any()), changed_hdv, cav_changed, merged, past_end))
    assert any(h for _, h, *_ in seen["hdv overtakes"])
    assert any(c for _, _, c, _, _ in seen["cav weave"])
    assert any(m for *_, m, _ in seen["ramp merge"]) and any(m for *_, m, _ in seen["hdv merge"])
    assert all(c for c, *_ in seen["obstacle"]) and any(c for c, *_ in seen["side crash"])
    assert all(p for *_, p in seen["past 520"])


@pytest.mark.slow
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("stream", MULTI_STREAMS)
def test_multi_lane_parity_seeded_full(mode, stream):
    for seed in range(100, 112):  # 12 seeds x 3 modes x 3 streams = 108 episodes
        run_pair(mode, stream, seed=seed, lanes=2)
    for seed in range(200, 203):  # and supervised
        run_pair(mode, stream, seed=seed, lanes=2, tn=8)


@pytest.mark.slow
def test_multi_lane_parity_hand_built_full():
    for _label, stream, scene in MULTI_SCENES:
        run_pair("hard", stream, scene=scene, lanes=2)
        run_pair("hard", stream, scene=scene, lanes=2, tn=5)
