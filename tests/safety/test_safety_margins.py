"""margin_trace (the paper's Fig. 6): one candidate's prediction and its safety margin per sub-step, as the
supervisor's report-mode decision predicts and scores it."""

import numpy as np

from repro.safety import decide, draw_noise
from repro.safety.supervisor import margin_trace
from repro.sim import dynamics as dyn


def test_the_trace_is_the_reports_prediction_and_score(states):
    rng = np.random.default_rng(7)
    checked = 0
    for state, proposed, last in states("hard", 24, tn=8):
        sigma, gain = draw_noise(rng, state.n_cav, state.n, state.f.shape[1])
        _, rep = decide(state.clone(), proposed, last, 8, sigma, gain, report=True)
        before = (state.f.copy(), state.k.copy())
        for ego in range(state.n_cav):
            for a in np.flatnonzero(rep.valid[ego]):
                acts = rep.joint[ego].copy()
                acts[ego] = a
                tr = margin_trace(state, acts, gain, 8, ego)
                assert tr.margin == rep.margins[ego, a] and tr.crash_substep == rep.candidate_conflict[ego, a]
                assert np.array_equal(tr.trajectory, rep.trajectories[ego, a])
                scored = tr.margins[: tr.crash_substep] if tr.crash_substep > 0 else tr.margins
                assert tr.margins.shape == (24,) and scored.min() == tr.margin
                assert tr.lanes.shape == (25, state.n) and np.array_equal(tr.lanes[0], state.k[dyn.LANE, : state.n])
                checked += 1
        assert np.array_equal(state.f, before[0]) and np.array_equal(state.k, before[1])  # the state is not touched
    assert checked > 100
