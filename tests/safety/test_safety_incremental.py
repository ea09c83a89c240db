"""The fast path's shortcuts are exact: per-vehicle dynamics equal the real loops bit for bit, and an
incremental prediction (re-simulating only the vehicles a changed action can reach) equals the full one."""

from __future__ import annotations

import numpy as np
import pytest

from repro.safety import draw_noise
from repro.safety import supervisor as S
from repro.sim import VehicleSpec
from repro.sim import dynamics as dyn
from repro.sim.rules import FASTER, IDLE, SPEED_LEVELS


@pytest.mark.parametrize("mode", ["easy", "hard"])
def test_per_vehicle_dynamics_equal_the_loops(states, mode):
    rng = np.random.default_rng(0)
    for st, a, _ in states(mode, 120, 8):
        n = st.n
        _, gain = draw_noise(rng, st.n_cav, n, st.f.shape[1])
        f1, k1 = st.f.copy(), st.k.copy()
        f2, k2 = st.f.copy(), st.k.copy()
        for i in range(st.n_cav):
            dyn.apply_meta_action(f1, k1, i, a[i])
            dyn.apply_meta_action(f2, k2, i, a[i])
        for _ in range(6):
            dyn.act(f1, k1, n, gain)
            for i in range(n):
                dyn.act_one(f2, k2, n, i, gain)
            assert np.array_equal(f1, f2) and np.array_equal(k1, k2)
            dyn.integrate(f1, k1, n, dyn.DT)
            for i in range(n):
                dyn.integrate_one(f2, k2, i, dyn.DT)
            assert np.array_equal(f1, f2) and np.array_equal(k1, k2)
            dyn.rules.resolve_collisions(f1[dyn.X], f1[dyn.Y], f1[dyn.H], f1[dyn.V], k1[dyn.CRASHED], n)
            dyn.rules.resolve_collisions(f2[dyn.X], f2[dyn.Y], f2[dyn.H], f2[dyn.V], k2[dyn.CRASHED], n)


def _rollout(ws, st, acts, gain, tn, ego, src, dst, inc, base_acts, cav_step):
    iw = ws.iw
    return S.rollout(st.f, st.k, st.n, st.n_cav, acts, gain, 3 * tn, ego, ws.fs, ws.ks, ws.tf, ws.tk, src, dst,
                     inc, base_acts, iw[S.W_IND], iw[S.W_JOIN], iw[S.W_DLIST], False, -2, 0.0,
                     np.zeros((1, 1, 2)), cav_step)


@pytest.mark.parametrize("mode", ["medium", "hard"])
@pytest.mark.parametrize("tn", [3, 8])
def test_incremental_prediction_equals_the_full_one(states, mode, tn):
    rng = np.random.default_rng(4)
    ws = S.Workspace(12, 6)
    phases = 4 * 3 * tn
    grew = 0
    for st, _, _ in states(mode, 80, tn, seed=2):
        n, nc = st.n, st.n_cav
        _, gain = draw_noise(rng, nc, n, st.f.shape[1])
        base = rng.integers(0, 5, nc)
        cs = np.zeros(nc, np.int64)
        _rollout(ws, st, base, gain, tn, 0, 1, 0, False, base, cs)  # full prediction, taped in tape 0
        base_tf, base_tk = ws.tf[0].copy(), ws.tk[0].copy()
        for _ in range(3):
            acts = base.copy()
            idx = rng.choice(nc, int(rng.integers(1, nc + 1)), replace=False)
            acts[idx] = rng.integers(0, 5, len(idx))
            ego = int(rng.integers(0, nc))
            ws.tf[0], ws.tk[0] = base_tf, base_tk
            inc = _rollout(ws, st, acts, gain, tn, ego, 0, 1, True, base, cs)
            f_inc, k_inc, cs_inc = ws.fs.copy(), ws.ks.copy(), cs.copy()
            iw = ws.iw
            S._rebase(ws.tf, ws.tk, 0, 1, True, iw[S.W_DLIST], inc[3], iw[S.W_JOIN], phases)
            merged_f, merged_k = ws.tf[0, :phases, :, :n].copy(), ws.tk[0, :phases, :, :n].copy()
            ws.tf[0], ws.tk[0] = base_tf, base_tk
            full = _rollout(ws, st, acts, gain, tn, ego, 0, 1, False, base, cs)
            assert inc[:3] == full[:3]
            np.testing.assert_array_equal(f_inc[:, :n], ws.fs[:, :n])
            np.testing.assert_array_equal(k_inc[:, :n], ws.ks[:, :n])
            np.testing.assert_array_equal(cs_inc, cs)
            np.testing.assert_array_equal(merged_f, ws.tf[1, :phases, :, :n])  # the rebased tape
            np.testing.assert_array_equal(merged_k, ws.tk[1, :phases, :, :n])
            grew += inc[3] > int((acts != base).sum())
    assert grew > 0  # some predictions pulled other vehicles into the re-simulated set


@pytest.mark.parametrize("tn", [3, 8, 14])
def test_fast_path_equals_full_simulation(states, tn):
    """Reuse, incremental predictions and candidate pruning change no decision and no conflict."""
    rng = np.random.default_rng(8)
    ws = S.Workspace(12, 6)
    for mode in ("easy", "medium", "hard"):
        for st, a, last in states(mode, 100, tn, seed=3):
            sigma, gain = draw_noise(rng, st.n_cav, st.n, st.f.shape[1])
            S.run_kernel(st, a, last, tn, sigma, gain, ws)
            nc = st.n_cav
            fast = ws.out_i[[S.R_EXEC, S.R_CONFLICT], :nc].copy()
            S.run_kernel(st, a, last, tn, sigma, gain, ws, full=True)
            np.testing.assert_array_equal(fast, ws.out_i[[S.R_EXEC, S.R_CONFLICT], :nc])



def test_actions_with_the_same_meta_action_state_share_a_prediction(scene_env):
    """FASTER at the top speed level gives the state IDLE gives: a CAV proposing it after executing IDLE is
    not re-simulated (the second-checked CAV's proposal reuses the first prediction), and the decisions and
    conflicts are the full prediction's."""
    top = float(SPEED_LEVELS[-1])
    env = scene_env([VehicleSpec("cav", ("a", "b", 0), 60.0, top), VehicleSpec("cav", ("a", "b", 0), 80.0, top),
                     VehicleSpec("hdv", ("a", "b", 0), 110.0, 24.0)], tn=8, last=[IDLE, IDLE])
    st = env.traffic_state()
    sigma, gain = draw_noise(np.random.default_rng(0), st.n_cav, st.n, st.f.shape[1])
    ws = S.Workspace(12, 6)
    proposed, last = np.array([FASTER, FASTER]), np.array([IDLE, IDLE])
    S.run_kernel(st, proposed, last, 8, sigma, gain, ws)
    fast = ws.out_i[[S.R_EXEC, S.R_CONFLICT], :2].copy()
    order, rollouts = ws.out_i[S.R_ORDER, :2].tolist(), ws.out_i[S.R_ROLLOUTS, :2].copy()
    assert ws.out_i[S.R_BOUND, :2].tolist() == [0, 0]
    assert rollouts[order[0]] == 1 and rollouts[order[1]] == 0
    S.run_kernel(st, proposed, last, 8, sigma, gain, ws, full=True)
    np.testing.assert_array_equal(fast, ws.out_i[[S.R_EXEC, S.R_CONFLICT], :2])


def test_equivalent_actions_share_predictions_on_seeded_states(states):
    """Seeded Hard states with the IDLE proposals of CAVs at the top speed level turned into FASTER (the same
    state): the shortcut fires, and the decisions and conflicts are the full prediction's."""
    rng = np.random.default_rng(12)
    ws = S.Workspace(12, 6)
    fired = 0
    for st, a, last in states("hard", 150, 8, seed=5):
        nc = st.n_cav
        a = np.where((st.k[dyn.SIDX, :nc] == len(SPEED_LEVELS) - 1) & (a == IDLE), FASTER, a)
        sigma, gain = draw_noise(rng, nc, st.n, st.f.shape[1])
        S.run_kernel(st, a, last, 8, sigma, gain, ws)
        fast = ws.out_i[[S.R_EXEC, S.R_CONFLICT], :nc].copy()
        fired += int(((a != last) & (ws.out_i[S.R_ROLLOUTS, :nc] == 0) & (ws.out_i[S.R_BOUND, :nc] == 0)).sum())
        S.run_kernel(st, a, last, 8, sigma, gain, ws, full=True)
        np.testing.assert_array_equal(fast, ws.out_i[[S.R_EXEC, S.R_CONFLICT], :nc])
    assert fired > 0
