"""Drawing: training-curve panels (Fig. 8-14), the merging cost (Fig. 3), the policy snapshots (Fig. 15), the road
(also for the scene figures of :mod:`repro.figures.scenes`)."""

from __future__ import annotations

from repro.experiments import registry
from repro.figures.style import MODE_TITLES, palette
from repro.scenario import CAV_COLOR, HDV_COLOR, RAMP_Y, ROAD_END

YLABEL = {"eval_return": "Evaluation reward", "train_speed": "Average speed (m/s)"}


def tex_label(label: str) -> str:
    return label.replace("T_n", "$T_n$").replace("w_c", "$w_c$")


def curves(art: registry.Artifact, df, plt):
    """1 x len(panels) axes, one mean +- std band per series, styled after the authors' script."""
    panels = art.panels
    fig, axes = plt.subplots(1, len(panels), figsize=(20, 4) if len(panels) == 3 else (8, 4.5), squeeze=False)
    colors = palette(10)
    for ax, mode in zip(axes[0], panels, strict=True):
        sub = df[df.panel == mode]
        for g in (g for g in art.groups if g.mode == mode):
            s = sub[sub.series == g.label]
            if s.empty:
                continue
            c = colors[g.color if g.color is not None else 0]
            x, m, sd = s.epoch.to_numpy(), s["mean"].to_numpy(), s["std"].to_numpy()
            ax.plot(x, m, color=c, ls=":" if g.dashed else "-", label=tex_label(g.label))
            ax.fill_between(x, m - sd, m + sd, color=c, alpha=0.3, lw=0)
        ax.set_title(MODE_TITLES.get(mode, mode))
        ax.set_xlabel("Evaluation epochs")
        if ax is axes[0][0]:
            ax.set_ylabel(YLABEL[art.metric])
        if mode in art.ylim and not sub.empty:
            lo, hi = art.ylim[mode]  # the paper's range, widened if our data leave it
            span = max(hi - lo, 1.0)
            dlo, dhi = float((sub["mean"] - sub["std"]).min()), float((sub["mean"] + sub["std"]).max())
            ax.set_ylim(min(lo, dlo - 0.05 * span), max(hi, dhi + 0.05 * span))
    # one legend entry per series, from whichever panels draw it (a partial cache may miss some)
    by_label = {}
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            by_label.setdefault(lab, h)
    order = [tex_label(g.label) for g in art.groups]
    labels = sorted(by_label, key=order.index)
    handles = [by_label[lab] for lab in labels]
    if handles:  # one row under the panels: clear of the data (the authors' lower-right legend hid curves)
        fig.tight_layout(rect=(0, 0.1, 1, 1))
        fig.legend(handles, labels, loc="lower center", ncol=len(handles), fontsize=13, frameon=False)
    else:
        fig.tight_layout()
    return fig


def merging_cost_frame():
    import numpy as np
    import pandas as pd

    from repro.sim.road import MERGE_END, MERGE_START
    from repro.sim.rules import merging_cost

    d = np.linspace(0.0, MERGE_END - MERGE_START, 201)
    return pd.DataFrame({"distance_m": d, "x_m": MERGE_START + d,
                         "r_m": [merging_cost(float(MERGE_START + v)) for v in d]})


def merging_cost(df, plt):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(df.distance_m, df.r_m, color=palette()[3])
    ax.set_xlabel("Distance travelled on the merge lane x (m)")
    ax.set_ylabel("Merging cost $r_m$")
    ax.set_xlim(df.distance_m.min(), df.distance_m.max())
    fig.tight_layout()
    return fig


SNAPSHOT_STEPS = (25, 37, 50)


def draw_road(ax, lanes: int = 1, lines: bool = False, color: str = "0.9"):
    """Every lane of the road with ``lanes`` through lanes as a 4 m band (sine for the ramp's converging
    section); with ``lines`` also its markings (continuous / striped edges, as highway-env draws them)."""
    import numpy as np

    from repro.sim.road import LANE_WIDTH, SINE, road_spec

    for lane in road_spec(lanes).lanes:
        x = np.linspace(lane.start[0], lane.end[0], 120)
        if lane.kind == SINE:
            y = lane.start[1] + lane.amplitude * np.sin(lane.pulsation * (x - lane.start[0]) + lane.phase)
        else:
            y = np.linspace(lane.start[1], lane.end[1], 120)
        ax.fill_between(x, y - LANE_WIDTH / 2, y + LANE_WIDTH / 2, color=color, lw=0)
        if lines:
            for side, kind in zip((-1, 1), lane.line_types, strict=True):
                if kind != "none":
                    ax.plot(x, y + side * LANE_WIDTH / 2, color="0.35", lw=1.0,
                            ls="-" if kind == "continuous" else (0, (3, 3)))


def policy(df, plt):
    """Snapshots of one recorded test episode at steps 25/37/50, then the CAV speeds over the episode.

    ``df``: one row per (step, vehicle): step, vehicle, is_cav, x, y, speed (policy_episode.csv).
    """
    colors = palette()
    fig = plt.figure(figsize=(12, 8))
    gs = fig.add_gridspec(len(SNAPSHOT_STEPS) + 1, 1, height_ratios=[1] * len(SNAPSHOT_STEPS) + [2.5])
    for k, step in enumerate(SNAPSHOT_STEPS):
        ax = fig.add_subplot(gs[k])
        s = df[df.step == step]
        draw_road(ax)
        for row in s.itertuples():
            c = CAV_COLOR if row.is_cav else HDV_COLOR
            ax.add_patch(plt.Rectangle((row.x - 2.5, row.y - 1.0), 5.0, 2.0, color=c))
            if row.is_cav:
                ax.annotate(str(int(row.vehicle) + 1), (row.x, row.y), ha="center", va="center", fontsize=9,
                            color="white")
        ax.set_xlim(0.0, ROAD_END)  # the road; vehicles past its end are not displayed (paper §V)
        ax.set_ylim(RAMP_Y + 3, -3)  # y grows downwards, as in highway-env's frames
        ax.set_yticks([])
        ax.grid(False)
        ax.set_ylabel(f"t={step}", fontsize=12)
        ax.tick_params(labelsize=10)
    ax = fig.add_subplot(gs[-1])
    for vid, s in df[df.is_cav.astype(bool)].groupby("vehicle"):
        ax.plot(s.step, s.speed, label=f"vehicle {int(vid) + 1}", color=colors[int(vid) % 10])
    for step in SNAPSHOT_STEPS:
        ax.axvline(step, color="0.5", ls=":", lw=1)
    ax.set_xlabel("Time step", fontsize=14)
    ax.set_ylabel("Speed (m/s)", fontsize=14)
    ax.tick_params(labelsize=12)
    ax.legend(fontsize=11, ncol=3)
    fig.tight_layout()
    return fig
