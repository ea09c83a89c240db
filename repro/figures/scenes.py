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
- **Fig. 7** (``metric="scenario_settings"``, analytic), the scenario settings: spawn points, segment
  lengths and vehicle counts of Easy / Medium / Hard, one and two through lanes (repro.sim.scene).

Replays check that they reproduce the cached test episode (same return as test.csv).  Fig. 1 and Fig. 5 replay
the policy's proposals from the run's action log (``test_actions/``, written by the first replay, re-derived by
the tests), so they import no torch; without a log the policy acts again.
"""

from __future__ import annotations

import numpy as np

from repro.experiments import registry
from repro.figures.style import palette
from repro.runs import RunStatus

SCENE_METRICS = ("scene", "conflict", "scenario_settings")
VIEW = (270.0, 470.0)  # the merge area of the authors' videos (600 px at 3 px/m around x = 370)
CAR_LENGTH, CAR_WIDTH = 5.0, 2.0
SCENE_COLUMNS = ["run", "test_seed", "step", "vehicle", "kind", "x", "y", "heading", "speed", "lane"]
CONFLICT_COLUMNS = ["test_seed", "step", "tn", "ego", "other", "proposed", "executed", "kind", "vehicle", "is_cav",
                    "action", "substep", "x", "y", "heading", "valid", "crash_substep", "margin"]
SETTINGS_COLUMNS = ["kind", "lanes", "lane", "x", "y", "mode", "cav_min", "cav_max", "hdv_min", "hdv_max",
                    "length_m"]


def build(art: registry.Artifact, budget: str, data_dir):
    """(data frame, render(df, plt)) of a scene figure."""
    if art.metric == "scenario_settings":
        return settings_frame(), settings
    run_dir = _run_dir(art, budget, data_dir)
    if art.metric == "scene":
        return scene_frame(run_dir), scene
    return conflict_frame(run_dir), conflict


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

    colors = palette()
    fig, (top, zoom) = plt.subplots(2, 1, figsize=(16, 4.4), height_ratios=[1, 2.4])
    for ax, x_range in ((top, (0.0, ROAD_END)), (zoom, VIEW)):
        draw_road(ax, lines=True)
        _merge_marks(ax, label=ax is zoom)
        for r in df.itertuples():
            cav = r.kind == "cav"
            _vehicle(ax, plt, r.x, r.y, r.heading, colors[0] if cav else colors[2])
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
    handles = [plt.Rectangle((0, 0), 1, 1, color=colors[0]), plt.Rectangle((0, 0), 1, 1, color=colors[2])]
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

    from repro import runs
    from repro.experiments import replay
    from repro.sim import road

    run = replay.load_run(run_dir)
    if run.cfg.tn is None:
        raise ValueError(f"{run_dir.name} has no safety supervisor")
    if getattr(run.cfg, "supervisor_mode", "paper") != "paper":  # the report replayed is the paper mode's
        raise ValueError(f"{run_dir.name}: the conflict scene is drawn for paper-mode supervisor runs only")
    test = runs.read_run_csv(run.path, runs.TEST_CSV)
    obstacle = road.road_spec(run.lanes).obstacle
    for index in np.flatnonzero(test["interventions"].to_numpy() > 0):
        row, hits = _vehicle_conflicts(replay, run, int(index), obstacle)
        if hits:
            return (row, *hits[0])
    raise ValueError(f"{run_dir.name}: no replacement with a vehicle conflict in the final test")


def _vehicle_conflicts(replay, run, index: int, obstacle):
    """(test row, [(step, pre, report, ego, other)]) of one replayed test episode: at each step with a
    replacement, the first replaced CAV in the supervisor's order, if its conflict is with a vehicle."""
    hits = []

    def look(env, pre, info):
        if pre is None or hits or not info["interventions"].any():
            return
        rep = replay.supervisor_report(pre, info["proposed_actions"], env.tn)
        ego = next(i for i in rep.order if rep.interventions[i])
        other = nearest_other(rep.trajectory(ego), ego, rep.conflict[ego], obstacle)
        if other >= 0:
            hits.append((info["step"], pre, rep, ego, other))

    return replay.replay_test_episode(run, index, look), hits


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
    from repro.sim import road, rules

    colors = palette()
    meta = df.iloc[0]
    ego, other, tn = int(meta.ego), int(meta.other), int(meta.tn)
    cand = df[df.kind == "candidate"].set_index("action")
    k_crash = int(cand.crash_substep[int(meta.proposed)])
    names = rules.ACTION_NAMES
    fig = plt.figure(figsize=(16, 5.2))
    gs = fig.add_gridspec(1, 2, width_ratios=[3.2, 1])
    ax = fig.add_subplot(gs[0])
    draw_road(ax, lines=True)
    _merge_marks(ax, label=False)
    scene_rows = df[df.kind == "scene"]
    for r in scene_rows.itertuples():
        focus = r.vehicle in (ego, other)
        _vehicle(ax, plt, r.x, r.y, r.heading, colors[0] if r.is_cav else colors[2], alpha=1.0 if focus else 0.35)
    label = {ego: f"CAV {ego} (ego)", other: f"{'CAV' if scene_rows.is_cav.iloc[other] else 'HDV'} {other}"}
    for r in scene_rows[scene_rows.vehicle.isin([ego, other])].itertuples():
        ax.text(r.x, r.y - 1.7, label[r.vehicle], ha="center", va="bottom", fontsize=11)
    styles = {("proposal", ego): (colors[3], "--", f"ego, proposal {names[int(meta.proposed)]}"),
              ("proposal", other): (colors[2] if not scene_rows.is_cav.iloc[other] else colors[0], "--",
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


# --- Fig. 7: scenario settings ----------------------------------------------------------------------------
SEGMENTS = ("straight", "ramp converging", "merge section", "after the merge")


def settings_frame():
    """Spawn points (world x, y of each point without noise), road segments and densities, per road."""
    import pandas as pd

    from repro.sim import road, scene

    rows = []
    for lanes in road.THROUGH_LANES:
        spec = road.road_spec(lanes)
        for lane, points in scene.SPAWN_BY_LANES[lanes]:
            code = spec.lane_code(lane)
            for s in points:
                x, y = road.lane_position(code, float(s), 0.0)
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
