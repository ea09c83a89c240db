"""Properties of the supervisor on many states from seeded random rollouts, and a brute-force check of
its predictions and margins."""

from __future__ import annotations

import math

import numpy as np
import pytest

from repro.safety import decide, draw_noise
from repro.sim import dynamics as dyn
from repro.sim import rules
from repro.sim.road import BC1, OBSTACLE_X

MODES = ("easy", "medium", "hard")


@pytest.mark.parametrize("mode", MODES)
def test_safe_proposals_stand_and_replacements_are_valid(states, mode):
    rng = np.random.default_rng(1)
    replaced = 0
    for tn in (3, 8):
        for st, a, last in states(mode, 200, tn):
            sigma, gain = draw_noise(rng, st.n_cav, st.n, st.f.shape[1])
            executed, rep = decide(st, a, last, tn, sigma, gain, report=True)
            fast, none = decide(st, a, last, tn, sigma, gain)
            assert none is None
            np.testing.assert_array_equal(fast, executed)  # the fast path decides as the report path
            for i in range(st.n_cav):
                if rep.conflict[i] is None:
                    assert executed[i] == a[i]
                elif executed[i] != a[i]:
                    replaced += 1
                    assert rep.valid[i, executed[i]], "a replacement must be valid under the mask"
    assert replaced > 0


def test_predicted_actions_of_the_other_cavs(states):
    """Checked (higher-priority) CAVs are predicted with their decided action, the others with the action
    they executed at the previous step, the ego with its proposal."""
    rng = np.random.default_rng(6)
    for st, a, last in states("hard", 80, 8):
        sigma, gain = draw_noise(rng, st.n_cav, st.n, st.f.shape[1])
        executed, rep = decide(st, a, last, 8, sigma, gain, report=True)
        for r, ego in enumerate(rep.order):
            expected = last.copy()
            expected[rep.order[:r]] = executed[rep.order[:r]]
            expected[ego] = a[ego]
            np.testing.assert_array_equal(rep.joint[ego], expected)


def _margin(f, k, n, ego, lane_change):
    """Eq. 11 at one state, written out again in Python."""
    x, lane = f[dyn.X], k[dyn.LANE]
    if lane_change:
        slots = [j for j in rules.neighbour_slots(ego, x, lane, n) if j >= 0]
        m = min([rules.HEADWAY_CAP] + [abs(x[j] - x[ego]) for j in slots])
    else:
        m = rules.headway_distance(ego, x, f[dyn.Y], lane, n)
    if lane[ego] == BC1:
        m = min(m, OBSTACLE_X - x[ego])
    return m


def _brute_force(st, acts, ego, tn, gain):
    """Re-simulate one candidate on a clone, sub-step by sub-step: (crash sub-step or -1, min margin,
    x/y trajectory)."""
    s = st.clone()
    n, n_cav = s.n, s.n_cav
    lane_change = acts[ego] in (rules.LANE_LEFT, rules.LANE_RIGHT)
    for i in range(n_cav):
        dyn.apply_meta_action(s.f, s.k, i, acts[i])
    crash, rmin, traj = -1, math.inf, [s.f[[dyn.X, dyn.Y], :n].T.copy()]
    for t in range(3 * tn):
        if t > 0 and t % 3 == 0:
            for i in range(n_cav):
                dyn.apply_meta_action(s.f, s.k, i, rules.IDLE)
        dyn.substep(s.f, s.k, n, gain)
        traj.append(s.f[[dyn.X, dyn.Y], :n].T.copy())
        if crash < 0:
            rmin = min(rmin, _margin(s.f, s.k, n, ego, lane_change))
            if s.k[dyn.CRASHED, ego]:
                crash = t + 1
    return crash, rmin, np.array(traj)


@pytest.mark.parametrize("mode", ["medium", "hard"])
def test_report_matches_a_brute_force_recomputation(states, mode):
    tn = 8
    rng = np.random.default_rng(2)
    checked = stepped = 0
    for st, a, last in states(mode, 40, tn, seed=1):
        sigma, gain = draw_noise(rng, st.n_cav, st.n, st.f.shape[1])
        _, rep = decide(st, a, last, tn, sigma, gain, report=True)
        for ego in range(st.n_cav):
            for act in range(rules.N_ACTIONS):
                if rep.candidate_conflict[ego, act] == -2:
                    continue  # not predicted (invalid and not the proposal)
                acts = rep.joint[ego].copy()
                acts[ego] = act
                crash, rmin, traj = _brute_force(st, acts, ego, tn, gain)
                assert rep.candidate_conflict[ego, act] == crash
                assert rep.margins[ego, act] == rmin
                np.testing.assert_array_equal(rep.trajectory(ego, act), traj)
                checked += 1
                # the prediction is the environment's own step function: TrafficState.step with the
                # actions, then IDLE, reproduces it (when no CAV crashes: step stops at a CAV crash)
                s = st.clone()
                ok = True
                for p in range(tn):
                    ran = s.step(acts if p == 0 else np.full(st.n_cav, rules.IDLE), gain=gain)
                    if ran < 3:
                        ok = False
                        break
                    np.testing.assert_array_equal(s.f[[dyn.X, dyn.Y], :st.n].T, traj[3 * (p + 1)])
                stepped += ok
    assert checked > 200 and stepped > 100


def test_decisions_do_not_depend_on_the_workspace(states):
    """A reused workspace (the env's) gives the same decisions as a fresh one."""
    from repro.safety.supervisor import Workspace

    ws = Workspace(12, 6)
    rng = np.random.default_rng(5)
    for st, a, last in states("hard", 60, 8):
        sigma, gain = draw_noise(rng, st.n_cav, st.n, st.f.shape[1])
        e1, _ = decide(st, a, last, 8, sigma, gain, workspace=ws)
        e2, _ = decide(st, a, last, 8, sigma, gain)
        np.testing.assert_array_equal(e1, e2)
