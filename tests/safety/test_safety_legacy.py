"""The legacy supervisor (the authors' code, reference-code.md §6): exact decisions on hand-built scenes, its
quirks, both backends, determinism and the random draws, and the config / run-id / CLI / index plumbing."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from repro.envs import make_env
from repro.safety import legacy
from repro.sim import Scene
from repro.sim import dynamics as dyn
from repro.sim.rules import FASTER, IDLE, LANE_LEFT, LANE_RIGHT, SLOWER
from repro.sim.scene import cav, hdv

AB0, BC0, BC1, CD0 = ("a", "b", 0), ("b", "c", 0), ("b", "c", 1), ("c", "d", 0)
ROOT = Path(__file__).resolve().parents[2]


def _env(vehicles, tn: int = 8, mode: str = "legacy", backend: str = "fast"):
    env = make_env("hard", backend=backend, tn=tn, supervisor_mode=mode, seed=0)
    env.reset(scene=Scene(tuple(vehicles)))
    return env


def _decide(vehicles, proposed, tn: int = 8):
    env = _env(vehicles, tn)
    executed, info = env.supervisor.supervise(env, np.asarray(proposed), report=True)
    return env, executed, info["supervisor_report"]


def _steps(rep, cav_index):
    return [(r.substep, r.action) for r in rep.replacements[cav_index]]


# --- hand-built scenes: exact characteristic decisions --------------------------------------------------
def test_conflict_with_the_front_slot_is_replaced_by_the_first_argmax_room():
    # 25 m/s behind a 15 m/s HDV 15 m ahead (its front slot): IDLE collides at sub-step 16
    env, executed, rep = _decide([cav(AB0, 100.0, 25.0), hdv(AB0, 115.0, 15.0)], [IDLE])
    assert rep.slots.tolist() == [[1, -1, -1, -1]]
    assert _steps(rep, 0) == [(16, SLOWER)] and executed.tolist() == [SLOWER]
    rooms = rep.replacements[0][0].rooms
    assert np.isnan(rooms[[LANE_LEFT, LANE_RIGHT]]).all()  # masked on a-b-0: not candidates
    assert rooms[SLOWER] > rooms[IDLE] > 0 > rooms[FASTER]  # FASTER's signed gap: predicted past the HDV
    # the room of the chosen SLOWER = min over points 0..15 of x_front - x_ego, below the cap of 100; the
    # ego's trajectory up to the collision point is that candidate's
    t = 15
    gaps = rep.trajectories[1][: t + 1, legacy.P_X] - rep.trajectories[0][: t + 1, legacy.P_X]
    assert rooms[SLOWER] == pytest.approx(min(100.0, gaps.min()), abs=1e-12)


def test_ties_go_to_idle_the_first_candidate():
    # hit from behind with no front vehicle: every room is the cap 100, so IDLE (first) replaces SLOWER
    env, executed, rep = _decide([cav(AB0, 100.0, 20.0), hdv(AB0, 90.0, 25.0)], [SLOWER])
    assert rep.slots.tolist() == [[-1, 1, -1, -1]]
    assert _steps(rep, 0) == [(9, IDLE)] and executed.tolist() == [IDLE]
    np.testing.assert_array_equal(rep.replacements[0][0].rooms, [np.nan, 100.0, np.nan, 100.0, 100.0])


def test_ramp_cav_toward_the_obstacle_brakes_where_the_paper_mode_merges():
    # the room cap 420 - x uses the frozen lane (b-c-1) for every candidate, LANE_LEFT included
    vehicles = [cav(BC1, 70.0, 25.0)]
    env, executed, rep = _decide(vehicles, [IDLE])
    assert _steps(rep, 0) == [(17, SLOWER)] and executed.tolist() == [SLOWER]
    rooms = rep.replacements[0][0].rooms
    assert rooms[SLOWER] > rooms[LANE_LEFT] > rooms[IDLE] > 0 > rooms[FASTER]
    assert rooms[IDLE] == pytest.approx(420.0 - (320.0 + 70.0 + 25.0 * 17 / 15), abs=1e-9)  # at the collision point
    env = _env(vehicles, mode="paper")
    paper, _ = env.supervisor.supervise(env, np.array([IDLE]))
    assert paper.tolist() == [LANE_LEFT]


def test_a_conflict_outside_the_four_slots_goes_unseen():
    # ego on c-d-0 (slots: lanes b-c-0 / c-d-0 only); a CAV merging from b-c-1 behind it is not a slot
    vehicles = [cav(CD0, 2.0, 10.0), cav(BC1, 75.0, 25.0)]
    proposed = [IDLE, LANE_LEFT]
    env, executed, rep = _decide(vehicles, proposed)
    assert rep.slots[0].tolist() == [-1, -1, -1, -1] and rep.slots[1].tolist() == [0, -1, -1, -1]
    assert rep.conflict[0] is None and executed[0] == IDLE  # the ego's proposal is executed
    assert rep.conflict[1] is not None  # the merging CAV sees the ego (a slot of its own)
    # with the proposals, the two collide with each other within the horizon
    st = env.traffic_state().clone()
    for _ in range(8):
        st.step(np.array(proposed))
        if st.k[dyn.CRASHED, :2].any():
            break
    assert st.k[dyn.CRASHED, :2].tolist() == [1, 1]
    assert math.hypot(st.f[dyn.X, 0] - st.f[dyn.X, 1], st.f[dyn.Y, 0] - st.f[dyn.Y, 1]) < 5.0


def test_only_the_first_replacement_is_committed():
    # a slow ramp CAV (speed level 10: no SLOWER) near the merge end, an HDV beside it: FASTER collides at
    # sub-step 11 -> IDLE; IDLE collides at 20 -> LANE_LEFT in the prediction, but IDLE stays committed
    env, executed, rep = _decide([cav(BC1, 84.0, 10.0), hdv(BC0, 90.0, 10.0)], [FASTER])
    assert _steps(rep, 0) == [(11, IDLE), (20, LANE_LEFT)]
    assert [r.committed for r in rep.replacements[0]] == [True, False]
    assert executed.tolist() == [IDLE]
    assert np.isnan(rep.replacements[0][0].rooms[[LANE_RIGHT, SLOWER]]).all()


def test_faster_is_predicted_with_the_target_rising_every_substep():
    env, executed, rep = _decide([cav(AB0, 100.0, 25.0)], [FASTER])
    assert executed.tolist() == [FASTER] and rep.conflict == [None]
    traj = rep.trajectories[0]
    np.testing.assert_array_equal(traj[:, legacy.P_TSPEED], 25.0 + 5.0 * np.arange(1, 25))  # 30 ... 145
    v = traj[:, legacy.P_V]
    assert v.max() > 40.0 and v[-1] == pytest.approx(40.0, abs=0.25)  # past the 30 m/s level, to the clamp


def test_lower_priority_cavs_are_predicted_with_their_proposals():
    # A (x = 110, behind an HDV 18 m ahead: lower p, checked first); B 20 m behind A
    vehicles = [cav(AB0, 110.0, 25.0), cav(AB0, 90.0, 25.0), hdv(AB0, 128.0, 25.0)]
    _, executed, rep = _decide(vehicles, [IDLE, FASTER])
    assert rep.order == [0, 1] and rep.slots[0].tolist() == [2, 1, -1, -1]
    assert _steps(rep, 0) == [(21, SLOWER)]  # B's FASTER, predicted as proposed, runs into A
    _, executed, rep = _decide(vehicles, [IDLE, IDLE])
    assert rep.conflict == [None, None] and executed.tolist() == [IDLE, IDLE]


def test_an_ego_propagated_as_a_neighbour_restarts_from_the_real_state():
    vehicles = [cav(AB0, 110.0, 25.0), cav(AB0, 90.0, 25.0), hdv(AB0, 128.0, 25.0)]
    env, _, rep = _decide(vehicles, [IDLE, IDLE])
    assert rep.order == [0, 1] and rep.slots[0][1] == 1  # B was propagated during A's check
    st = env.traffic_state().clone()
    legacy.mdp_step(st.f, st.k, 1, IDLE)  # one predictor step from the real state
    assert rep.trajectories[1][0, legacy.P_X] == st.f[dyn.X, 1]
    assert rep.trajectories[1][0, legacy.P_X] < 92.0  # not continued from the end of A's check


def test_hdv_command_is_predicted_once_and_held():
    # the front HDV brakes behind its own leader 60 m ahead (IDM, times the drawn factor); the leader is in
    # no slot of the CAV and is never predicted
    vehicles = [cav(AB0, 100.0, 25.0), hdv(AB0, 130.0, 25.0), hdv(AB0, 190.0, 25.0)]
    env, executed, rep = _decide(vehicles, [IDLE])
    assert rep.slots.tolist() == [[1, -1, -1, -1]]
    st = env.traffic_state()
    front, _ = dyn.neighbour_vehicles(st.f, st.n, 1, st.k[dyn.LANE, 1])
    assert front == 2
    acc = min(max(dyn.idm_acceleration(st.f, st.k, 1, 2) * rep.gain[0, 0, 1], -6.0), 6.0)
    assert -6.0 < acc < -1.0
    v = rep.trajectories[1][:, legacy.P_V]
    np.testing.assert_allclose(np.diff(v), acc * dyn.DT, rtol=0, atol=1e-12)  # constant acceleration
    assert np.isnan(rep.trajectories[2]).all()


def test_neighbours_crashed_flags_are_reset_after_a_replacement():
    # an HDV crashed in the real simulation stays put in the prediction until the ego's replacement resets
    # its flag; then it moves with the command predicted at the first sub-step
    env = _env([cav(AB0, 100.0, 25.0), hdv(AB0, 115.0, 10.0)])
    env.state.k[dyn.CRASHED, 1] = 1
    executed, info = env.supervisor.supervise(env, np.array([IDLE]), report=True)
    rep = info["supervisor_report"]
    assert _steps(rep, 0) == [(7, SLOWER)] and executed.tolist() == [SLOWER]
    x = rep.trajectories[1][:, legacy.P_X]
    np.testing.assert_array_equal(x[:7], 115.0)
    np.testing.assert_allclose(np.diff(x[6:]), 10.0 * dyn.DT, rtol=0, atol=1e-9)


def test_priority_order_on_a_known_scene():
    # 0: a-b-0, free road (hd = 60); 1: merge section at x = 350, free; 2: a-b-0 with an HDV 15 m ahead
    vehicles = [cav(AB0, 100.0, 25.0), cav(BC1, 30.0, 25.0), cav(AB0, 200.0, 25.0), hdv(AB0, 215.0, 25.0)]
    env = _env(vehicles)
    rng_copy = np.random.Generator(np.random.PCG64())
    rng_copy.bit_generator.state = env.rng.bit_generator.state
    _, info = env.supervisor.supervise(env, np.full(3, IDLE), report=True)
    rep = info["supervisor_report"]
    h = 0.5 * np.log(np.array([60.0, 60.0, 15.0]) / 30.0)
    np.testing.assert_allclose(rep.headway_term, h, rtol=0, atol=1e-12)
    u = rng_copy.random(3)
    np.testing.assert_array_equal(rep.prio_u, u)
    expected = h + np.array([0.0, -0.5 - 0.3, 0.0]) + 0.001 * u
    np.testing.assert_allclose(rep.priority, expected, rtol=0, atol=1e-12)
    assert rep.order == [1, 2, 0]  # ascending; the paper mode takes 2 (the shortest headway) first
    from repro.safety import decide, draw_noise

    st = env.traffic_state()
    sigma, gain = draw_noise(np.random.default_rng(0), 3, st.n, st.f.shape[1])
    assert decide(st, np.full(3, IDLE), np.full(3, IDLE), 8, sigma, gain, report=True)[1].order == [2, 1, 0]


# --- random draws, determinism, both backends --------------------------------------------------------
def test_draws_come_from_the_env_generator_in_a_fixed_order_and_count():
    n_cav, n = 3, 7
    prio_u, gain = legacy.draw_noise(np.random.default_rng(7), n_cav, n, 9)
    ref = np.random.default_rng(7)
    np.testing.assert_array_equal(prio_u, ref.random(n_cav))
    u = ref.uniform(0.95, 1.05, (n_cav, n - n_cav, 2))  # per check, per HDV: [steering, acceleration]
    np.testing.assert_array_equal(gain[:, 1, n_cav:n], u[:, :, 0])
    np.testing.assert_array_equal(gain[:, 0, n_cav:n], u[:, :, 1])
    assert (gain[:, :, :n_cav] == 1).all() and (gain[:, :, n:] == 1).all()
    assert legacy.draw_count(n_cav, n) == n_cav + 2 * n_cav * (n - n_cav)
    # the count does not depend on what the prediction finds: safe and conflicting proposals draw the same
    vehicles = [cav(AB0, 100.0, 25.0), cav(AB0, 60.0, 25.0), hdv(AB0, 115.0, 15.0), hdv(AB0, 20.0, 25.0)]
    states = []
    for proposed in ([SLOWER, IDLE], [FASTER, FASTER]):
        env = _env(vehicles)
        start = env.rng.bit_generator.state
        executed, _ = env.supervisor.supervise(env, np.array(proposed))
        states.append(env.rng.bit_generator.state)
        ref = np.random.Generator(np.random.PCG64())
        ref.bit_generator.state = start
        ref.random(legacy.draw_count(2, 4))
        assert env.rng.bit_generator.state == ref.bit_generator.state
    assert states[0] == states[1]


def _play(backend, seed, steps=100, lanes=1):
    env = make_env("hard", backend=backend, tn=8, supervisor_mode="legacy", lanes=lanes)
    _, info = env.reset(seed=seed)
    rng = np.random.default_rng([seed, 3])
    log = []
    for _ in range(steps):
        a = np.array([rng.choice(np.flatnonzero(r)) for r in info["action_mask"]])
        mask = info["action_mask"].copy()
        _, _, term, _, info = env.step(a)
        log.append((a, info["executed_actions"].copy(), mask, env.vehicle_states()))
        if term:
            break
    return env, log


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_both_backends_take_the_same_legacy_decisions(seed):
    fast, log_f = _play("fast", seed)
    highway, log_h = _play("highway", seed)
    assert len(log_f) == len(log_h)
    for (a_f, e_f, _, _), (a_h, e_h, _, _) in zip(log_f, log_h, strict=True):
        np.testing.assert_array_equal(a_f, a_h)
        np.testing.assert_array_equal(e_f, e_h)
    assert sum(int((e != a).sum()) for a, e, _, _ in log_f) > 0  # the supervisor did replace actions
    assert fast.rng.bit_generator.state == highway.rng.bit_generator.state


@pytest.mark.parametrize("lanes", [1, 2])
def test_same_seed_same_decisions_and_replacements_are_valid(lanes):
    _, log1 = _play("fast", 11, lanes=lanes)
    _, log2 = _play("fast", 11, lanes=lanes)
    assert len(log1) == len(log2)
    for (a1, e1, m1, s1), (a2, e2, _, s2) in zip(log1, log2, strict=True):
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(e1, e2)
        assert s1 == s2
        replaced = e1 != a1
        assert m1[replaced, e1[replaced]].all()  # a replacement is a mask-valid candidate


# --- config, run ids, CLI, index, evaluation ---------------------------------------------------------------
def test_config_field_and_hash_rule():
    from repro import runs
    from repro.algos.config import TrainConfig

    assert runs.LATER_FIELDS["supervisor_mode"] == "paper"
    paper = TrainConfig(tn=8)
    assert paper.supervisor_mode == "paper" and "supervisor_mode" not in runs.semantic_config(paper)
    assert runs.run_id(TrainConfig(tn=8, supervisor_mode="paper")) == runs.run_id(paper)
    leg = TrainConfig(tn=8, supervisor_mode="legacy")
    assert runs.semantic_config(leg)["supervisor_mode"] == "legacy"
    assert runs.config_hash(leg) != runs.config_hash(paper)
    assert runs.run_name(leg) == "ma2c-hard-local-wc200-tn8-legacy-store-proposed-s0"
    assert runs.run_name(TrainConfig(tn=8, supervisor_mode="legacy", lanes=2)) == \
        "ma2c-hard-local-wc200-tn8-legacy-lanes2-store-proposed-s0"
    # without a supervisor the mode does nothing: neither hashed nor named
    assert runs.run_id(TrainConfig(supervisor_mode="legacy")) == runs.run_id(TrainConfig())
    with pytest.raises(ValueError) as e:
        TrainConfig(tn=8, supervisor_mode="coded")
    assert "supervisor_mode" in str(e.value) and "'paper' or 'legacy'" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(ValueError, match="supervisor_mode"):
        make_env("easy", tn=3, supervisor_mode="authors")


def test_every_cached_run_keeps_its_id_and_name():
    from repro import runs
    from repro.algos.config import CONFIGS, from_manifest

    checked = 0
    for d in sorted((ROOT / "data" / "runs").iterdir()):
        m = json.loads((d / "manifest.json").read_text())
        if m["config"]["algo"] not in CONFIGS:
            continue
        cfg = from_manifest(CONFIGS[m["config"]["algo"]], m["config"])
        assert (runs.run_id(cfg), runs.run_name(cfg)) == (d.name, m["name"]), d.name
        checked += 1
    assert checked > 100


def test_a_run_config_maps_to_its_env_with_its_mode():
    from repro.algos.config import TrainConfig, from_manifest

    base = dataclasses.asdict(TrainConfig(tn=8))
    del base["supervisor_mode"]  # a manifest written before the field existed
    assert from_manifest(TrainConfig, base).supervisor_mode == "paper"
    cfg = from_manifest(TrainConfig, {**base, "supervisor_mode": "legacy"})
    assert cfg.task.tn == 8 and cfg.task.supervisor_mode == "legacy" and cfg.task.supervised
    env = make_env(cfg.task)
    assert (env.tn, env.supervisor.mode) == (8, "legacy") and isinstance(env.supervisor, legacy.LegacySupervisor)


def test_cli_option(capsys):
    from repro.cli import main

    code = main(["train", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert code == 0 and "--supervisor-mode" in out and "paper or legacy" in out
    for argv, needle in [(["--supervisor-mode", "coded", "--tn", "8"], "unknown supervisor_mode 'coded'"),
                         (["--algo", "mappo", "--supervisor-mode", "legacy"], "does not apply")]:
        code = main(["train", "--episodes", "1", *argv])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and err[0].startswith("error: ") and needle in err[0], err


def test_index_has_a_supervisor_mode_column(tmp_path):
    from repro.experiments.cache import INDEX_COLUMNS, index_rows, write_index

    configs = {"leg": {"algo": "ma2c", "tn": 8, "supervisor_mode": "legacy"}, "old": {"algo": "ma2c", "tn": 8},
               "bs": {"algo": "ma2c", "tn": None, "supervisor_mode": "legacy"}, "bench": {"algo": "mappo", "tn": None}}
    for name, cfg in configs.items():
        d = tmp_path / "runs" / name
        d.mkdir(parents=True)
        (d / "manifest.json").write_text(json.dumps({"run_id": name, "config": cfg, "status": "complete"}))
    rows = {r["run_id"]: r["supervisor_mode"] for r in index_rows(tmp_path)}
    assert rows == {"leg": "legacy", "old": "paper", "bs": None, "bench": None}
    assert "supervisor_mode" in INDEX_COLUMNS
    header = write_index(tmp_path).read_text().splitlines()[0].split(",")
    assert tuple(header) == INDEX_COLUMNS


def test_a_legacy_run_trains_and_is_tested_in_its_own_mode(tmp_path, monkeypatch):
    from repro import runs
    from repro.algos import evaluate
    from repro.algos.config import TrainConfig
    from repro.algos.ma2c import train
    from repro.safety import supervisor

    calls = []
    real = legacy.LegacySupervisor.step
    monkeypatch.setattr(legacy.LegacySupervisor, "step", lambda self, env, a: calls.append(1) or real(self, env, a))

    def paper_kernel(*args, **kwargs):
        raise AssertionError("the paper-mode supervisor ran for a legacy run")

    monkeypatch.setattr(supervisor, "run_kernel", paper_kernel)
    cfg = TrainConfig(mode="easy", tn=3, supervisor_mode="legacy", episodes=2, eval_every=2, eval_episodes=1)
    run_dir = train(cfg, tmp_path / runs.run_id(cfg), progress=False)
    assert "-tn3-legacy-" in run_dir.name
    assert runs.read_manifest(run_dir)["config"]["supervisor_mode"] == "legacy"
    trained = len(calls)
    assert trained > 0
    rows = evaluate.test_rows(run_dir, seeds=evaluate.TEST_SEEDS[:1])
    assert len(rows) == 1 and len(calls) > trained
