"""The paper's scene figures, drawn from the simulator and the run cache.

- **Fig. 1** (``metric="scene"``), the merge scenario: a real Hard scene, the state of the first final-test
  episode of the cached Hard run at the step with the most vehicles in the merge area (x in 270-470 m,
  the authors' viewport; ties: the earliest), on the whole road with the merge section marked.
- **Fig. 5** (``metric="conflict"``), the trajectory conflict: the first supervisor replacement of the
  cached supervised Hard run's final test (episodes in test order, replayed with their own generator
  streams) whose predicted collision is with another vehicle; drawn from its
  :class:`~repro.safety.SupervisorReport`: the ego's predicted trajectory under its proposal, the
  conflicting vehicle's (the vehicle nearest the ego at the predicted collision sub-step), the
  replacement's, the collision sub-step, and every candidate's prediction.
- **Fig. 6** (``metric="margins"``), the safety margins (paper §IV-B, Eq. 11): in the first final-test episode of the
  cached supervised Hard run with a supervisor replacement, the first decision of a CAV on the merge section
  that may turn left, with all four neighbour slots filled and a vehicle ahead within the margin cap; its
  prediction turning left (LANE_LEFT) and keeping straight (IDLE) as the supervisor runs them
  (:func:`repro.safety.supervisor.margin_trace`: its ``rollout`` and ``safety_margin``), the margin at every
  predicted sub-step, and the vehicles setting the minimum.
- **Fig. 7** (``metric="scenario_settings"``, analytic), the scenario settings: spawn points, segment
  lengths and vehicle counts of Easy / Medium / Hard, one and two through lanes (repro.sim.scene).

Replays check that they reproduce the cached test episode (same return as test.csv).  Fig. 1, 5 and 6 replay
the policy's proposals from the run's action log (``test_actions/``, written by the first replay, re-derived by
the tests), so they import no torch; without a log the policy acts again.
"""

from __future__ import annotations

import numpy as np

from repro.experiments import registry
from repro.figures import memo
from repro.figures.style import palette
from repro.runs import RunStatus
from repro.scenario import CAV_COLOR, HDV_COLOR

SCENE_METRICS = ("scene", "conflict", "margins", "scenario_settings")
VIEW = (270.0, 470.0)  # the merge area of the authors' videos (600 px at 3 px/m around x = 370)
CAR_LENGTH, CAR_WIDTH = 5.0, 2.0
SCENE_COLUMNS = ["run", "test_seed", "step", "vehicle", "kind", "x", "y", "heading", "speed", "lane"]
CONFLICT_COLUMNS = ["test_seed", "step", "tn", "ego", "other", "proposed", "executed", "kind", "vehicle", "is_cav",
                    "action", "substep", "x", "y", "heading", "valid", "crash_substep", "margin"]
MARGIN_COLUMNS = ["test_seed", "step", "tn", "ego", "proposed", "executed", "case", "action", "kind", "vehicle",
                  "is_cav", "substep", "x", "y", "heading", "lane", "margin", "crash_substep", "role"]
SETTINGS_COLUMNS = ["kind", "lanes", "lane", "x", "y", "mode", "cav_min", "cav_max", "hdv_min", "hdv_max",
                    "length_m"]


REPLAY_MODULE = "repro.experiments.replay"  # what replays the test episodes a scene is taken from


def build(art: registry.Artifact, budget: str, data_dir):
    """(data frame, render(df, plt)) of a scene figure; a fresh process reads the frame of a replayed scene from
    its memo (:mod:`repro.figures.memo`, keyed by the code and the run's files)."""
    if art.metric == "scenario_settings":
        return settings_frame(), settings
    run_dir = _run_dir(art, budget, data_dir)
    compute, render, columns = replayed(art.metric)
    if not memo.fresh(REPLAY_MODULE):
        return compute(run_dir), render
    return memoized_frame(art.metric, run_dir, compute, columns), render


def replayed(metric: str):
    """(frame of a run directory, render, columns) of the scene figure ``metric`` taken from a replayed test episode."""
    return {"scene": (scene_frame, scene, SCENE_COLUMNS), "margins": (margins_frame, margins, MARGIN_COLUMNS),
            "conflict": (conflict_frame, conflict, CONFLICT_COLUMNS)}[metric]


def memoized_frame(metric: str, run_dir, compute, columns):
    """``compute(run_dir)``'s frame through its memo (the run's files, its action log included, are the key)."""
    import pandas as pd

    from repro import runs

    files = sorted(p for p in run_dir.rglob("*") if p.is_file() and p.name not in (runs.CHECKPOINT, ".lock"))
    rows = memo.rows(metric, memo.key(metric, run_dir.name, files=files),
                     lambda: compute(run_dir).to_dict("records"))
    return pd.DataFrame(rows, columns=columns)


def _run_dir(art, budget, data_dir):
    from repro.experiments.results import find_runs

    found = find_runs(art, budget, data_dir, allow_partial=False, need=RunStatus.COMPLETE)
    return next(iter(found.records.values()))[0].path


def _lane_name(code: int) -> str:
    from repro.sim import road

    return "-".join(map(str, road.LANE_TABLE[int(code)].index))


# --- Fig. 1: the merge scenario ---------------------------------------------------------------------------
def scene_frame(run_dir):
    """One row per vehicle of the chosen step of the run's first test episode (see the module doc)."""
    import pandas as pd

    from repro.experiments import replay

    run = replay.load_run(run_dir)
    steps = []

    def keep(env, pre, info):
        x, y, h, v, lane, _, is_cav, _ = env.arrays()
        steps.append((info["step"], x[:env.n].copy(), y[:env.n].copy(), h[:env.n].copy(), v[:env.n].copy(),
                      lane[:env.n].copy(), is_cav[:env.n].copy()))

    row = replay.replay_test_episode(run, 0, keep)
    in_view = [int(((s[1] >= VIEW[0]) & (s[1] <= VIEW[1])).sum()) for s in steps]
    step, x, y, h, v, lane, is_cav = steps[int(np.argmax(in_view))]  # argmax: the first maximum
    return pd.DataFrame({"run": run_dir.name, "test_seed": int(row["seed"]), "step": step,
                         "vehicle": np.arange(len(x)), "kind": np.where(is_cav, "cav", "hdv"), "x": x, "y": y,
                         "heading": h, "speed": v, "lane": [_lane_name(c) for c in lane]})[SCENE_COLUMNS]


def _vehicle(ax, plt, x, y, heading, color, **kw):
    """A 5 x 2 m vehicle body at (x, y) along ``heading``."""
    from matplotlib.transforms import Affine2D

    body = plt.Rectangle((x - CAR_LENGTH / 2, y - CAR_WIDTH / 2), CAR_LENGTH, CAR_WIDTH, color=color, **kw)
    body.set_transform(Affine2D().rotate_around(x, y, heading) + ax.transData)
    ax.add_patch(body)


def _merge_marks(ax, lanes: int = 1, label: bool = True):
    """The merge section (shaded, with its length L) and the obstacle closing it."""
    from repro.sim import road

    spec = road.road_spec(lanes)
    merge = next(ln for ln in spec.lanes if ln.index[:2] == ("b", "c") and ln.forbidden)
    yc = merge.start[1]
    ax.fill_between([road.MERGE_START, road.MERGE_END], yc - road.LANE_WIDTH / 2, yc + road.LANE_WIDTH / 2,
                    color=palette()[1], alpha=0.18, lw=0)
    ox, oy = spec.obstacle
    ax.add_patch(__import__("matplotlib").patches.Rectangle((ox - 1, oy - 1), 2, 2, color="0.15"))
    if label:
        ax.annotate("", (road.MERGE_START, yc + 3.2), (road.MERGE_END, yc + 3.2),
                    arrowprops=dict(arrowstyle="<->", color="0.2", lw=1))
        ax.text((road.MERGE_START + road.MERGE_END) / 2, yc + 3.4, "merge section, L = 100 m", ha="center",
                va="top", fontsize=11)


def _road_axes(ax, x_range, lanes: int = 1, pad: float = 4.0):
    from repro.sim import road

    spec = road.road_spec(lanes)
    ys = [y for ln in spec.lanes for y in (ln.start[1], ln.end[1])]
    ax.set_xlim(*x_range)
    ax.set_ylim(max(ys) + road.LANE_WIDTH / 2 + pad, min(ys) - road.LANE_WIDTH / 2 - pad)  # y down, as on screen
    ax.set_yticks([])
    ax.grid(False)


def scene(df, plt):
    """The whole road (top) and the merge area x = 270-470 m (bottom), both in true proportions."""
    from repro.figures.draw import ROAD_END, draw_road

    fig, (top, zoom) = plt.subplots(2, 1, figsize=(16, 4.4), height_ratios=[1, 2.4])
    for ax, x_range in ((top, (0.0, ROAD_END)), (zoom, VIEW)):
        draw_road(ax, lines=True)
        _merge_marks(ax, label=ax is zoom)
        for r in df.itertuples():
            cav = r.kind == "cav"
            _vehicle(ax, plt, r.x, r.y, r.heading, CAV_COLOR if cav else HDV_COLOR)
            if cav and ax is zoom and x_range[0] <= r.x <= x_range[1]:
                ax.text(r.x, r.y - 1.4, f"CAV {int(r.vehicle)}", ha="center", va="bottom", fontsize=10)
        _road_axes(ax, x_range, pad=4.0)
        ax.set_aspect("equal")  # true proportions: 5 x 2 m vehicles on 4 m lanes
        ax.tick_params(labelsize=11)
    top.axvspan(*VIEW, color="0.5", alpha=0.12, lw=0)
    top.text(2, -2.4, "through lane", fontsize=10, va="bottom")
    top.text(2, 13.0, "ramp", fontsize=10, va="top")
    zoom.annotate("", (VIEW[0] + 25, -4.0), (VIEW[0] + 3, -4.0), arrowprops=dict(arrowstyle="->", color="0.3"))
    zoom.set_xlabel("x (m)", fontsize=13)
    handles = [plt.Rectangle((0, 0), 1, 1, color=CAV_COLOR), plt.Rectangle((0, 0), 1, 1, color=HDV_COLOR)]
    n_cav, n_hdv = int((df.kind == "cav").sum()), int((df.kind == "hdv").sum())
    top.legend(handles, [f"CAV ({n_cav})", f"HDV ({n_hdv})"], loc="lower right", fontsize=11, ncol=2,
               frameon=False, bbox_to_anchor=(1.0, 1.0))
    top.set_title(f"Hard test episode (seed {int(df.test_seed.iloc[0])}), t = {int(df.step.iloc[0]) / 5:.1f} s: "
                  f"the road, and the merge area {VIEW[0]:.0f}-{VIEW[1]:.0f} m", fontsize=13, loc="left")
    fig.tight_layout()
    return fig


# --- Fig. 5: the trajectory conflict ----------------------------------------------------------------------
def nearest_other(traj: np.ndarray, ego: int, substep: int, obstacle) -> int:
    """The vehicle nearest the ego at ``substep`` of a predicted trajectory (n, 2 per sub-step), or -1 when
    the obstacle is nearer than every vehicle."""
    p = traj[substep]
    d = np.hypot(p[:, 0] - p[ego, 0], p[:, 1] - p[ego, 1])
    d[ego] = np.inf
    j = int(np.argmin(d))
    return -1 if np.hypot(obstacle[0] - p[ego, 0], obstacle[1] - p[ego, 1]) < d[j] else j


def find_conflict(run_dir):
    """(test row, step, pre-step state, report, ego, other) of the first replacement of the run's final
    test whose predicted collision is with another vehicle (ValueError if there is none)."""
    from repro.experiments import replay
    from repro.sim import road

    run, replaced = _supervised_run(run_dir)
    obstacle = road.road_spec(run.lanes).obstacle

    def vehicle_conflict(env, pre, info):
        """At a step with a replacement, the first replaced CAV in the supervisor's order, if its conflict is
        with a vehicle: (step, pre, report, ego, other)."""
        if not info["interventions"].any():
            return None
        rep = replay.supervisor_report(pre, info["proposed_actions"], env.tn)
        ego = next(i for i in rep.order if rep.interventions[i])
        other = nearest_other(rep.trajectory(ego), ego, rep.conflict[ego], obstacle)
        return (info["step"], pre, rep, ego, other) if other >= 0 else None

    for index in replaced:
        row, hit = _first_step(run, index, vehicle_conflict)
        if hit is not None:
            return (row, *hit)
    raise ValueError(f"{run_dir.name}: no replacement with a vehicle conflict in the final test")


def _supervised_run(run_dir):
    """(the cached run, indices of its final-test episodes with a supervisor replacement, in test order) of a
    paper-mode supervised run (ValueError otherwise)."""
    from repro import runs
    from repro.experiments import replay

    run = replay.load_run(run_dir)
    if run.cfg.tn is None:
        raise ValueError(f"{run_dir.name} has no safety supervisor")
    if getattr(run.cfg, "supervisor_mode", "paper") != "paper":  # the report replayed is the paper mode's
        raise ValueError(f"{run_dir.name}: the supervisor scenes are drawn for paper-mode supervisor runs only")
    test = runs.read_run_csv(run.path, runs.TEST_CSV)
    return run, [int(i) for i in np.flatnonzero(test["interventions"].to_numpy() > 0)]


def _first_step(run, index: int, pick):
    """(test row, the first ``pick(env, pre, info)`` that is not None over the steps of the replayed test
    episode, or None)."""
    from repro.experiments import replay

    hits = []

    def look(env, pre, info):
        if pre is not None and not hits and (hit := pick(env, pre, info)) is not None:
            hits.append(hit)

    row = replay.replay_test_episode(run, index, look)
    return row, hits[0] if hits else None


def conflict_frame(run_dir):
    """The decision (``test_seed``, ``step``, ``tn``, ``ego``, ``other``, ``proposed``, ``executed`` on every
    row) and its rows by ``kind``: ``scene`` (every vehicle at the decision), ``proposal`` / ``replacement``
    (predicted x, y of the ego and the conflicting vehicle per sub-step, 0 = now), ``candidate`` (each action
    of the ego: ``valid``, predicted ``crash_substep`` (-1 none, -2 not predicted) and min safety ``margin``)."""
    import pandas as pd

    from repro.sim import dynamics as dyn

    row, step, pre, rep, ego, other = find_conflict(run_dir)
    rows = []
    st = pre.state
    for i in range(st.n):
        rows.append({"kind": "scene", "vehicle": i, "is_cav": int(i < st.n_cav), "x": st.f[dyn.X, i],
                     "y": st.f[dyn.Y, i], "heading": st.f[dyn.H, i]})
    for kind, action in (("proposal", rep.proposed[ego]), ("replacement", rep.executed[ego])):
        traj = rep.trajectory(ego, int(action))
        for v in (ego, other):
            for k in range(traj.shape[0]):
                rows.append({"kind": kind, "vehicle": v, "is_cav": int(v < st.n_cav), "action": int(action),
                             "substep": k, "x": traj[k, v, 0], "y": traj[k, v, 1]})
    for a in range(rep.valid.shape[1]):
        rows.append({"kind": "candidate", "vehicle": ego, "is_cav": 1, "action": a, "valid": int(rep.valid[ego, a]),
                     "crash_substep": int(rep.candidate_conflict[ego, a]), "margin": float(rep.margins[ego, a])})
    meta = {"test_seed": int(row["seed"]), "step": int(step), "tn": int(rep.tn), "ego": int(ego), "other": int(other),
            "proposed": int(rep.proposed[ego]), "executed": int(rep.executed[ego])}
    return pd.DataFrame([{**meta, **r} for r in rows], columns=CONFLICT_COLUMNS)


def conflict(df, plt):
    from repro.figures.draw import draw_road
    from repro.scenario import ACTION_NAMES as names  # the scenario's, not rules' (numba): drawing compiles nothing
    from repro.sim import road

    colors = palette()
    meta = df.iloc[0]
    ego, other, tn = int(meta.ego), int(meta.other), int(meta.tn)
    cand = df[df.kind == "candidate"].set_index("action")
    k_crash = int(cand.crash_substep[int(meta.proposed)])
    fig = plt.figure(figsize=(16, 5.2))
    gs = fig.add_gridspec(1, 2, width_ratios=[3.2, 1])
    ax = fig.add_subplot(gs[0])
    draw_road(ax, lines=True)
    _merge_marks(ax, label=False)
    scene_rows = df[df.kind == "scene"]
    for r in scene_rows.itertuples():
        focus = r.vehicle in (ego, other)
        _vehicle(ax, plt, r.x, r.y, r.heading, CAV_COLOR if r.is_cav else HDV_COLOR, alpha=1.0 if focus else 0.35)
    label = {ego: f"CAV {ego} (ego)", other: f"{'CAV' if scene_rows.is_cav.iloc[other] else 'HDV'} {other}"}
    for r in scene_rows[scene_rows.vehicle.isin([ego, other])].itertuples():
        ax.text(r.x, r.y - 1.7, label[r.vehicle], ha="center", va="bottom", fontsize=11)
    styles = {("proposal", ego): (colors[3], "--", f"ego, proposal {names[int(meta.proposed)]}"),
              ("proposal", other): (HDV_COLOR if not scene_rows.is_cav.iloc[other] else CAV_COLOR, "--",
                                    f"{label[other]}, predicted"),
              ("replacement", ego): (colors[4], "-", f"ego, replacement {names[int(meta.executed)]}")}
    xs = []
    for (kind, v), (c, ls, lab) in styles.items():
        t = df[(df.kind == kind) & (df.vehicle == v)].sort_values("substep")
        xs += [t.x.min(), t.x.max()]
        ax.plot(t.x, t.y, color=c, ls=ls, lw=2, label=lab)
        steps = t[(t.substep > 0) & (t.substep % 3 == 0)]  # the end of each predicted policy step
        ax.plot(steps.x, steps.y, "o", color=c, ms=4)
        if kind == "proposal":
            for s in steps.itertuples():
                ax.text(s.x, s.y + (1.5 if v == ego else -1.1), str(int(s.substep) // 3), color=c, fontsize=9,
                        ha="center", va="center")
    hit = df[(df.kind == "proposal") & (df.substep == k_crash)]
    ax.plot(hit.x, hit.y, "x", color="k", ms=11, mew=2.5, label=f"predicted collision (sub-step {k_crash})")
    shown = df[df.kind.isin(["proposal", "replacement"])]
    ax.set_xlim(min(xs) - 10, max(xs) + 10)
    ax.set_ylim(shown.y.max() + road.LANE_WIDTH / 2 + 2.5, shown.y.min() - road.LANE_WIDTH / 2 - 2.5)
    ax.set_yticks([])
    ax.grid(False)
    ax.set_xlabel("x (m)", fontsize=13)
    ax.tick_params(labelsize=11)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=4, fontsize=10, frameon=False)
    ax.set_title(f"Hard test episode (seed {int(meta.test_seed)}), step {int(meta.step)}: CAV {ego} proposes "
                 f"{names[int(meta.proposed)]}, predicted to collide with {label[other]} "
                 f"{k_crash / 15:.2f} s ahead; the supervisor (T_n = {tn}) executes {names[int(meta.executed)]}",
                 fontsize=11, loc="left")
    # every candidate of the ego: min safety margin over its prediction, crash sub-step
    bx = fig.add_subplot(gs[1])
    order = list(range(len(names)))
    for a in order:
        r = cand.loc[a]
        if not r.valid:
            bx.barh(a, 0.0)
            bx.text(0.5, a, "not valid (mask)", va="center", fontsize=10, color="0.4")
            continue
        crash = r.crash_substep > 0
        bx.barh(a, r.margin, color=colors[3] if crash else colors[0], alpha=0.85)
        note = f"collision at sub-step {int(r.crash_substep)}" if crash else "no collision"
        bx.text(max(r.margin, 0) + 0.5, a, note, va="center", fontsize=10)
    bx.set_yticks(order, [names[a] + (" (proposed)" if a == int(meta.proposed) else "")
                          + (" (executed)" if a == int(meta.executed) else "") for a in order], fontsize=10)
    bx.invert_yaxis()
    bx.set_xlabel("min safety margin (m)", fontsize=12)
    bx.tick_params(axis="x", labelsize=10)
    bx.set_xlim(0, max(float(cand.margin.max(skipna=True)) * 1.9, 10.0))
    bx.set_title(f"candidates of CAV {ego}", fontsize=12)
    fig.tight_layout()
    return fig


# --- Fig. 6: the safety margins ---------------------------------------------------------------------------
# the two cases of Eq. 11: a lane change (the merge: LANE_LEFT) and keeping straight (IDLE)
MARGIN_CASES = (("lane_change", 0), ("straight", 1))  # (case, action): rules.LANE_LEFT, rules.IDLE
SLOT_ROLES = ("front", "rear")


def margin_ego(state) -> int:
    """The first CAV (index order) of a state that is on the merge section, not crashed, may turn left (action
    mask), has all four neighbour slots filled and a vehicle ahead within the margin cap; -1 if none."""
    from repro.safety.supervisor import MARGIN_CAP
    from repro.sim import dynamics as dyn
    from repro.sim import road, rules

    f, k, n = state.f, state.k, state.n
    x, lane = f[dyn.X], k[dyn.LANE]
    mask = np.zeros(rules.N_ACTIONS, np.bool_)
    for i in range(state.n_cav):
        if not road.IS_MERGE[lane[i]] or k[dyn.CRASHED, i]:
            continue
        rules.action_mask_row(x[i], f[dyn.Y, i], lane[i], k[dyn.SIDX, i], mask)
        if mask[rules.LANE_LEFT] and min(rules.neighbour_slots(i, x, lane, n)) >= 0 and \
                rules.headway_distance(i, x, f[dyn.Y], lane, n) < MARGIN_CAP:
            return i
    return -1


def find_margin_scene(run_dir):
    """(test row, step, pre-step state, proposed actions, ego) of Fig. 6's decision: the first step with a
    :func:`margin_ego` in the run's final-test episodes with a supervisor replacement, in test order."""
    def merging_ego(env, pre, info):
        ego = margin_ego(pre.state)
        return None if ego < 0 else (info["step"], pre, np.asarray(info["proposed_actions"]).copy(), ego)

    run, replaced = _supervised_run(run_dir)
    for index in replaced:
        row, hit = _first_step(run, index, merging_ego)
        if hit is not None:
            return (row, *hit)
    raise ValueError(f"{run_dir.name}: no merging CAV with four neighbours in the final test's supervised episodes")


def margin_vehicles(trace, ego: int, substep: int, lane_change: bool) -> tuple[list[tuple[int, str]], int]:
    """([(vehicle, role)] the margin considers, the vehicle setting it) at a predicted sub-step of a
    :class:`~repro.safety.supervisor.MarginTrace`: for a lane change the four neighbour slots (the shared rule,
    roles front/rear on the ego's own and the other lane), keeping straight the vehicle ahead at the margin.
    The setting vehicle is the first considered one at exactly the margin's x-distance; -1 = the 60 m cap,
    -2 = the obstacle."""
    from repro.safety.supervisor import MARGIN_CAP
    from repro.sim import rules

    x, lanes = np.ascontiguousarray(trace.trajectory[substep, :, 0]), np.ascontiguousarray(trace.lanes[substep])
    m = trace.margins[substep - 1]
    if lane_change:
        slots = rules.neighbour_slots(ego, x, lanes, len(x))
        own = rules.own_slot_pair(lanes[ego], x[ego])
        sides = ("own", "other") if own == 0 else ("other", "own")
        considered = [(int(j), f"{SLOT_ROLES[s % 2]}_{sides[s // 2]}") for s, j in enumerate(slots) if j >= 0]
    else:
        considered = [(j, "ahead") for j in range(len(x)) if j != ego and x[j] - x[ego] == m]
    setting = next((j for j, _ in considered if abs(x[j] - x[ego]) == m), -1 if m == MARGIN_CAP else -2)
    return considered, setting


def margins_frame(run_dir):
    """Fig. 6's data: the decision (``test_seed``, ``step``, ``tn``, ``ego``, ``proposed``, ``executed`` of the ego on
    every row) and its rows by ``kind``: ``scene`` (every vehicle now), then per ``case`` (lane_change /
    straight, its ``action``): ``trajectory`` (predicted x, y, lane of every vehicle per sub-step, 0 = now),
    ``margin`` (the margin at each sub-step), ``summary`` (the min-over-horizon margin the supervisor scores the
    candidate with, the first sub-step at that minimum, the vehicle setting it, the predicted crash sub-step) and
    ``considered`` (the vehicles the margin looks at, at that sub-step, with their ``role``)."""
    import pandas as pd

    from repro.experiments import replay
    from repro.safety.supervisor import margin_trace
    from repro.sim import dynamics as dyn

    row, step, pre, proposed, ego = find_margin_scene(run_dir)
    rep = replay.supervisor_report(pre, proposed, replay.load_run(run_dir).cfg.tn)
    _, gain = replay.supervisor_draws(pre)
    st = pre.state
    rows = [{"kind": "scene", "vehicle": i, "is_cav": int(i < st.n_cav), "x": st.f[dyn.X, i], "y": st.f[dyn.Y, i],
             "heading": st.f[dyn.H, i], "lane": int(st.k[dyn.LANE, i])} for i in range(st.n)]
    for case, action in MARGIN_CASES:
        acts = rep.joint[ego].copy()
        acts[ego] = action
        tr = margin_trace(st, acts, gain, rep.tn, ego)
        if tr.margin != rep.margins[ego, action]:  # the same prediction as the supervisor's decision
            raise RuntimeError(f"{run_dir.name}: the margin trace of action {action} is not the supervisor's")
        scored = tr.margins[: tr.crash_substep] if tr.crash_substep > 0 else tr.margins
        k = int(np.argmin(scored)) + 1
        considered, setting = margin_vehicles(tr, ego, k, case == "lane_change")
        c = {"case": case, "action": action}
        for s in range(tr.trajectory.shape[0]):
            rows += [{**c, "kind": "trajectory", "vehicle": v, "is_cav": int(v < st.n_cav), "substep": s,
                      "x": tr.trajectory[s, v, 0], "y": tr.trajectory[s, v, 1], "lane": int(tr.lanes[s, v])}
                     for v in range(st.n)]
        rows += [{**c, "kind": "margin", "vehicle": ego, "is_cav": 1, "substep": s + 1, "margin": m}
                 for s, m in enumerate(tr.margins)]
        rows.append({**c, "kind": "summary", "vehicle": setting, "substep": k, "margin": tr.margin,
                     "crash_substep": tr.crash_substep})
        rows += [{**c, "kind": "considered", "vehicle": j, "is_cav": int(j < st.n_cav), "substep": k,
                  "x": tr.trajectory[k, j, 0], "y": tr.trajectory[k, j, 1], "role": role} for j, role in considered]
    meta = {"test_seed": int(row["seed"]), "step": int(step), "tn": int(rep.tn), "ego": int(ego),
            "proposed": int(rep.proposed[ego]), "executed": int(rep.executed[ego])}
    return pd.DataFrame([{**meta, **r} for r in rows], columns=MARGIN_COLUMNS)


def _ghost(ax, plt, x, y, heading, color):
    """A vehicle's predicted body: an outline."""
    from matplotlib.transforms import Affine2D

    body = plt.Rectangle((x - CAR_LENGTH / 2, y - CAR_WIDTH / 2), CAR_LENGTH, CAR_WIDTH, fill=False, ec=color,
                         lw=1.6, ls=(0, (2, 1.5)))
    body.set_transform(Affine2D().rotate_around(x, y, heading) + ax.transData)
    ax.add_patch(body)


def margins(df, plt):
    """Left: the two cases on the road (now: filled bodies; the prediction: lines, and outlines at the sub-step
    of the minimum margin with the x-distances it takes the minimum over); right: the margin per sub-step."""
    from repro.figures.draw import draw_road
    from repro.scenario import ACTION_NAMES as names  # the scenario's, not rules' (numba): drawing compiles nothing
    from repro.scenario import SUBSTEPS

    colors = palette()
    meta = df.iloc[0]
    ego, tn = int(meta.ego), int(meta.tn)
    scene_rows = df[df.kind == "scene"].set_index("vehicle")
    who = {v: f"{'CAV' if r.is_cav else 'HDV'} {v}" for v, r in scene_rows.iterrows()}
    who[ego] += " (ego)"
    kind_color = {1: CAV_COLOR, 0: HDV_COLOR}
    case_color = {"lane_change": colors[3], "straight": colors[4]}
    case_title = {"lane_change": "turns left", "straight": "keeps straight"}
    rule = {"lane_change": "x-distance to the nearest front / rear vehicle on its and the other lane",
            "straight": "distance headway to the vehicle ahead"}
    ranges = [pd_concat_xy(df[(df.case == case) & (df.kind == "trajectory") & df.vehicle.isin(vs)], scene_rows.loc[vs])
              for case, vs in ((c, [ego, *df[(df.case == c) & (df.kind == "considered")].vehicle.astype(int)])
                               for c, _ in MARGIN_CASES)]
    x_range = (min(r[0] for r in ranges) - 8, max(r[1] for r in ranges) + 8)  # one scale for both cases
    fig = plt.figure(figsize=(16, 8.2))
    gs = fig.add_gridspec(2, 2, width_ratios=[2.7, 1], hspace=0.75, wspace=0.12)
    curves = fig.add_subplot(gs[:, 1])
    for r, (case, action) in enumerate(MARGIN_CASES):
        d = df[df.case == case]
        summary = d[d.kind == "summary"].iloc[0]
        k, setter = int(summary.substep), int(summary.vehicle)
        considered = d[d.kind == "considered"]
        involved = [ego] + [int(v) for v in considered.vehicle]
        traj = d[d.kind == "trajectory"]
        ax = fig.add_subplot(gs[r, 0])
        draw_road(ax, lines=True)
        _merge_marks(ax, label=False)
        for v, sr in scene_rows.iterrows():
            _vehicle(ax, plt, sr.x, sr.y, sr.heading, kind_color[int(sr.is_cav)], alpha=1.0 if v in involved else 0.3)
        for v in involved:
            t = traj[traj.vehicle == v].sort_values("substep")
            c = case_color[case] if v == ego else kind_color[int(scene_rows.is_cav[v])]
            ax.plot(t.x, t.y, color=c, lw=2.2 if v == ego else 1.4, ls="-" if v == ego else "--", zorder=3)
            at, prev = t[t.substep == k].iloc[0], t[t.substep == k - 1].iloc[0]
            heading = float(np.arctan2(at.y - prev.y, at.x - prev.x))
            _ghost(ax, plt, at.x, at.y, heading, c)
            ax.text(scene_rows.x[v], scene_rows.y[v] - 1.45, who[v], ha="center", va="bottom", fontsize=10.5,
                    zorder=5)
        e = traj[(traj.vehicle == ego) & (traj.substep == k)].iloc[0]
        ax.plot([e.x, e.x], [-2.6, 6.6], color="0.25", lw=1, ls=":", zorder=2)
        ax.text(e.x + 0.6, -2.7, f"ego at k = {k}", fontsize=9.5, color="0.25", va="bottom")
        for j in considered.itertuples():
            sets = int(j.vehicle) == setter
            ax.annotate("", (j.x, j.y), (e.x, j.y), zorder=4,
                        arrowprops=dict(arrowstyle="<->", color=colors[3] if sets else "0.45", lw=2.2 if sets else 1.0,
                                        shrinkA=0, shrinkB=0))
            if sets:
                ax.text((j.x + e.x) / 2, j.y + 0.45, f"$d_{{sm}}$ = {summary.margin:.2f} m", ha="center", va="top",
                        fontsize=11.5, color=colors[3], fontweight="bold", zorder=6,
                        bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.85))
        ax.set_xlim(*x_range)
        ax.set_ylim(7.5, -4.2)
        ax.set_yticks([])
        ax.grid(False)
        ax.tick_params(labelsize=11)
        ax.set_xlabel("x (m)", fontsize=12)
        setter_name = {-1: "the 60 m cap", -2: "the obstacle"}.get(setter, who.get(setter, str(setter)))
        ax.set_title(f"({'ab'[r]}) CAV {ego} {case_title[case]} ({names[action]})\nmargin: {rule[case]}\n"
                     f"minimum over the {SUBSTEPS * tn} predicted sub-steps: $d_{{sm}}$ = {summary.margin:.2f} m "
                     f"at k = {k} (t + {k / 15:.2f} s), set by {setter_name}", fontsize=11.5, loc="left")
        m = d[d.kind == "margin"].sort_values("substep")
        curves.plot(m.substep, m.margin, color=case_color[case], lw=2, marker="o", ms=3.5,
                    label=f"{case_title[case]} ({names[action]})")
        curves.plot([k], [summary.margin], "o", ms=11, mfc="none", mec=case_color[case], mew=2)
        curves.annotate(f"min {summary.margin:.2f} m", (k, summary.margin), (-12, 10 if r == 0 else -10),
                        textcoords="offset points", ha="right", va="bottom" if r == 0 else "top", fontsize=11,
                        color=case_color[case])
    curves.set_xlabel("predicted sub-step k (1/15 s)", fontsize=12)
    curves.set_ylabel("safety margin $d_{sm,k}$ (m)", fontsize=12)
    curves.set_xticks(range(0, SUBSTEPS * tn + 1, SUBSTEPS))
    lo, hi = curves.get_ylim()
    curves.set_ylim(lo - 0.08 * (hi - lo), hi)  # room for the lower minimum's label
    curves.tick_params(labelsize=11)
    curves.legend(fontsize=11, loc="upper right", frameon=False)
    curves.set_title(f"(c) CAV {ego}'s margin $d_{{sm,k}}$ per sub-step;\na candidate's score is its minimum "
                     "(Eq. 11)", fontsize=11.5, loc="left")
    fig.suptitle(f"Hard test episode (seed {int(meta.test_seed)}), step {int(meta.step)}, supervisor T_n = {tn}: "
                 f"CAV {ego} on the merge section (proposed {names[int(meta.proposed)]}, executed "
                 f"{names[int(meta.executed)]}); filled: now, outlined: at the minimum", fontsize=12.5, x=0.01,
                 y=1.0, ha="left")
    return fig


def pd_concat_xy(traj, now) -> tuple[float, float]:
    """The x range of some predicted and current positions."""
    return float(min(traj.x.min(), now.x.min())), float(max(traj.x.max(), now.x.max()))


# --- Fig. 7: scenario settings ----------------------------------------------------------------------------
SEGMENTS = ("straight", "ramp converging", "merge section", "after the merge")


def settings_frame():
    """Spawn points (world x, y of each point without noise), road segments and densities, per road."""
    import pandas as pd

    from repro.sim import road, road_kernels, scene

    rows = []
    for lanes in road.THROUGH_LANES:
        spec = road.road_spec(lanes)
        for lane, points in scene.SPAWN_BY_LANES[lanes]:
            code = spec.lane_code(lane)
            for s in points:
                x, y = road_kernels.lane_position(code, float(s), 0.0)
                rows.append({"kind": "spawn", "lanes": lanes, "lane": "-".join(map(str, lane)), "x": x, "y": y})
        start = 0.0
        for name, length in zip(SEGMENTS, road.ENDS, strict=True):
            rows.append({"kind": "segment", "lanes": lanes, "lane": name, "x": start, "length_m": length})
            start += length
        for mode in scene.MODES:
            (c0, c1), (h0, h1) = scene.density(mode, lanes)
            rows.append({"kind": "density", "lanes": lanes, "mode": mode, "cav_min": c0, "cav_max": c1,
                         "hdv_min": h0, "hdv_max": h1})
    return pd.DataFrame(rows, columns=SETTINGS_COLUMNS)


def settings(df, plt):
    from repro.figures.draw import ROAD_END, draw_road
    from repro.figures.style import MODE_TITLES

    colors = palette()
    roads = sorted(df.lanes.unique())
    fig = plt.figure(figsize=(16, 3.3 * len(roads)))
    gs = fig.add_gridspec(len(roads), 2, width_ratios=[4, 1.15])
    share = {1: "n // 2 of each kind on the through\nlane, the rest on the ramp",
             2: "n // 3 of each kind on each through\nlane, the rest on the ramp (HDVs\n"
                "beyond its free points: through lanes)"}
    for row, lanes in enumerate(roads):
        ax = fig.add_subplot(gs[row, 0])
        d = df[df.lanes == lanes]
        draw_road(ax, lanes, lines=True)
        _merge_marks(ax, lanes, label=False)
        for k, (lane, pts) in enumerate(d[d.kind == "spawn"].groupby("lane", sort=False)):
            ax.plot(pts.x, pts.y, marker="v", ls="none", ms=9, color=colors[[3, 1, 4][k]],
                    label=f"spawn points on {lane}")
        bottom = float(d[d.kind == "spawn"].y.max()) + 4.5
        for seg in d[d.kind == "segment"].itertuples():
            a, b = seg.x, seg.x + seg.length_m
            ax.annotate("", (a, bottom), (b, bottom), arrowprops=dict(arrowstyle="|-|", color="0.3", lw=1,
                                                                       shrinkA=0, shrinkB=0))
            text = f"L = {seg.length_m:g} m" if seg.lane == "merge section" else f"{seg.length_m:g} m"
            ax.text((a + b) / 2, bottom + 0.6, f"{text}\n{seg.lane}", ha="center", va="top", fontsize=10)
        _road_axes(ax, (0.0, ROAD_END), lanes)
        ax.set_ylim(bottom + 5.5, ax.get_ylim()[1])
        ax.tick_params(labelsize=11)
        ax.set_xlabel("x (m)" if row == len(roads) - 1 else "", fontsize=13)
        ax.set_title(f"({'ab'[row]}) {'single' if lanes == 1 else 'multiple'} through lane"
                     f"{'' if lanes == 1 else 's'} ({lanes})", fontsize=13, loc="left")
        ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=3, fontsize=10, frameon=False)
        tx = fig.add_subplot(gs[row, 1])
        tx.axis("off")
        lines = ["vehicles per episode (uniform)", ""]
        for r in d[d.kind == "density"].itertuples():
            lines.append(f"{MODE_TITLES[r.mode]:7s} {int(r.cav_min)}-{int(r.cav_max)} CAVs, "
                         f"{int(r.hdv_min)}-{int(r.hdv_max)} HDVs")
        lines += ["", share[lanes], "speed U[25, 27) m/s,", "position noise U[-1.5, 1.5) m"]
        tx.text(0.0, 0.95, "\n".join(lines), va="top", ha="left", fontsize=11,
                transform=tx.transAxes)
    fig.tight_layout()
    return fig
