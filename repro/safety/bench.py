"""``repro bench supervisor``: the supervisor's decision time and the collision rate it leaves.

(a) Timing, per mode x T_n: states are collected from seeded episodes (seeds 0, 1, ...) of a uniformly
random masked policy run under the supervisor with that horizon (the states a supervised training run
visits early on), then the numba decision (:func:`repro.safety.supervisor.run_kernel`: priorities, every
prediction, margins) is timed on each state with ``time.perf_counter`` -- best of ``repeats`` calls per
state, which removes the scheduler's preemptions on a shared machine -- and summarised as mean and p99
over the states.  The kernel is single-threaded: one core.  The simulator's own step from the same states
is timed the same way in the same run (``ms_per_sim_step``), so the decision's cost is also given as a
ratio to it (``ratio_vs_sim_step``); ``bounded_share`` is the share of CAVs whose proposal the reach bound
cleared without a prediction.  The paper's Table II times (28.13 ms for
Hard, T_n = 8) are given for reference; they are Python timings of the authors' supervisor with a
trained policy.

(b) Collision rate, per mode: the same random masked policy over ``episodes`` seeded episodes (env seed e,
policy generator ``SeedSequence([e, 99])``) with the supervisor off, at T_n = 3 and at T_n = 8; an episode
counts as crashed when any CAV crashed.
"""

from __future__ import annotations

import time

import numpy as np

from repro.envs import make_env
from repro.task import Task

# Paper Table II, "infer. time" (ms) of the n-step supervisor on the baseline (reference-code.md §11.3).
PAPER_MS = {
    "easy": {3: 4.90, 6: 7.62, 7: 8.30, 8: 8.93, 9: 10.07, 10: 11.08, 12: 12.62, 14: 14.71},
    "medium": {3: 14.75, 6: 14.64, 7: 16.78, 8: 17.55, 9: 19.40, 10: 21.29, 12: 23.22, 14: 26.89},
    "hard": {3: 14.75, 6: 23.13, 7: 25.69, 8: 28.13, 9: 31.45, 10: 35.93, 12: 39.43, 14: 50.13},
}
# Paper Table II collision rates of the baseline (bs = no supervisor) and with the supervisor, for reference
# (a trained policy there, a random one here).
PAPER_COLLISION = {
    "easy": {None: 0.0, 3: 0.0, 8: 0.0},
    "medium": {None: 0.07, 3: 0.03, 8: 0.0},
    "hard": {None: 0.16, 3: 0.14, 8: 0.0},
}
COLLISION_TNS = (None, 3, 8)


def _random_action(rng: np.random.Generator, mask: np.ndarray) -> np.ndarray:
    return np.array([rng.choice(np.flatnonzero(row)) for row in mask], np.int64)


def collect_states(mode: str, tn: int, count: int, seed: int = 0) -> list:
    """``count`` (state clone, proposed, last executed) tuples from seeded random-policy episodes run
    under the supervisor with horizon ``tn`` (the proposals are the policy's actions in those states)."""
    env = make_env(Task(mode=mode, backend="fast", tn=tn))
    rng = np.random.default_rng([seed, 1])
    out, episode = [], 0
    while len(out) < count:
        _, info = env.reset(seed=seed + episode)
        episode += 1
        while True:
            actions = _random_action(rng, info["action_mask"])
            out.append((env.traffic_state().clone(), actions, env.last_executed.copy()))
            _, _, terminated, _, info = env.step(actions)
            if terminated:
                break
    return out[:count]


def time_decisions(samples: list, tn: int, repeats: int = 3, seed: int = 0) -> dict:
    """Per-state decision time (best of ``repeats``, ms) of the numba kernel on ``samples``."""
    from repro.safety.supervisor import R_BOUND, Workspace, draw_noise, run_kernel

    n_max = max(s.f.shape[1] for s, _, _ in samples)
    ws = Workspace(n_max, max(s.n_cav for s, _, _ in samples), max(tn, 14))
    rng = np.random.default_rng(seed)
    ms = np.empty(len(samples))
    predictions = bounded = cavs = 0
    for j, (state, proposed, last) in enumerate(samples):
        sigma, gain = draw_noise(rng, state.n_cav, state.n, state.f.shape[1])
        run_kernel(state, proposed, last, tn, sigma, gain, ws)  # warm (first call: numba load)
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            predictions_j = run_kernel(state, proposed, last, tn, sigma, gain, ws)
            best = min(best, time.perf_counter() - t0)
        predictions += predictions_j
        bounded += int(ws.out_i[R_BOUND, :state.n_cav].sum())
        cavs += state.n_cav
        ms[j] = best * 1e3
    return {"ms_mean": float(ms.mean()), "ms_p99": float(np.percentile(ms, 99)),
            "predictions_per_step": predictions / len(samples), "bounded_share": bounded / max(cavs, 1)}


def time_sim_steps(samples: list, repeats: int = 3) -> float:
    """Mean over ``samples`` of the per-state time (best of ``repeats``, ms) of one simulator step from the
    state with its proposals: the fast backend's compiled step (meta-actions, 3 sub-steps, observation,
    rewards, masks; :func:`repro.sim.fast._env_step`), on a copy of the state, timed like the decision."""
    from repro.sim import rules
    from repro.sim.fast import _env_step

    c = max(max(s.n_cav for s, _, _ in samples), 1)
    obs = np.zeros((c, rules.OBS_VEHICLES, rules.OBS_FEATURES), np.float32)
    out, mask = np.zeros((3, c)), np.zeros((c, rules.N_ACTIONS), np.bool_)
    weights = np.array([200.0, 1.0, 4.0, 4.0, 0.0])
    ms = np.empty(len(samples))
    for j, (state, proposed, _) in enumerate(samples):
        f, k = state.f.copy(), state.k.copy()
        gain = np.ones((2, f.shape[1]))
        best = np.inf
        for r in range(repeats + 1):  # the first call warms up (numba load)
            np.copyto(f, state.f)
            np.copyto(k, state.k)
            t0 = time.perf_counter()
            _env_step(f, k, state.n, state.n_cav, proposed, False, gain, weights, obs, out, mask)
            if r > 0:
                best = min(best, time.perf_counter() - t0)
        ms[j] = best * 1e3
    return float(ms.mean())


def collision_rate(mode: str, tn: int | None, episodes: int) -> dict:
    env = make_env(Task(mode=mode, backend="fast", tn=tn))
    crashed = interventions = steps = 0
    for e in range(episodes):
        _, info = env.reset(seed=e)
        rng = np.random.default_rng([e, 99])
        while True:
            _, _, terminated, _, info = env.step(_random_action(rng, info["action_mask"]))
            steps += 1
            if "interventions" in info:
                interventions += int(info["interventions"].sum())
            if terminated:
                break
        crashed += bool(info["crashed"].any())
    return {"collision_rate": crashed / episodes, "episodes": episodes, "steps": steps,
            "interventions": interventions}


def bench_supervisor(modes, tns, states: int = 1000, episodes: int = 100) -> list[dict]:
    """(a) timing rows per mode x T_n, (b) collision-rate rows per mode for the supervisor off, T_n = 3
    and T_n = 8 (see the module doc)."""
    out = []
    for mode in modes:
        for tn in tns:
            samples = collect_states(mode, int(tn), states)
            t = time_decisions(samples, int(tn))
            sim_ms = time_sim_steps(samples)
            out.append({"kind": "timing", "mode": mode, "tn": int(tn), "ms_mean": t["ms_mean"],
                        "ms_p99": t["ms_p99"], "states": len(samples), "paper_ms": PAPER_MS[mode].get(int(tn)),
                        "predictions_per_step": t["predictions_per_step"], "bounded_share": t["bounded_share"],
                        "ms_per_sim_step": sim_ms, "ratio_vs_sim_step": t["ms_mean"] / sim_ms})
    for mode in modes:
        for tn in COLLISION_TNS:
            r = collision_rate(mode, tn, episodes)
            out.append({"kind": "collision", "mode": mode, "tn": tn, "collision_rate": r["collision_rate"],
                        "episodes": r["episodes"], "steps": r["steps"], "interventions": r["interventions"],
                        "paper_collision_rate": PAPER_COLLISION[mode].get(tn)})
    return out


def print_supervisor(result: list[dict], console) -> None:
    from rich.table import Table

    timing = [r for r in result if r["kind"] == "timing"]
    if timing:
        t = Table(title="supervisor decision time per env step (one core, numba kernel, random masked policy)")
        for col in ("mode", "T_n", "states", "mean (ms)", "p99 (ms)", "predictions/step", "CAVs bounded",
                    "sim step (ms)", "x sim step", "paper (ms)"):
            t.add_column(col, justify="right")
        for r in timing:
            t.add_row(r["mode"], str(r["tn"]), str(r["states"]), f"{r['ms_mean']:.3f}", f"{r['ms_p99']:.3f}",
                      f"{r.get('predictions_per_step', float('nan')):.2f}",
                      f"{r.get('bounded_share', float('nan')):.1%}",
                      f"{r.get('ms_per_sim_step', float('nan')):.3f}",
                      f"{r.get('ratio_vs_sim_step', float('nan')):.1f}",
                      "-" if r["paper_ms"] is None else f"{r['paper_ms']:.2f}")
        console.print(t)
    coll = [r for r in result if r["kind"] == "collision"]
    if coll:
        t = Table(title="collision rate of a uniformly random masked policy")
        for col in ("mode", "supervisor", "episodes", "collision rate", "interventions", "paper (trained bs)"):
            t.add_column(col, justify="right")
        for r in coll:
            paper = r.get("paper_collision_rate")
            t.add_row(r["mode"], "off" if r["tn"] is None else f"T_n = {r['tn']}", str(r["episodes"]),
                      f"{r['collision_rate']:.2f}", str(r.get("interventions", "")),
                      "-" if paper is None else f"{paper:.2f}")
        console.print(t)
