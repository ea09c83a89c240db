"""The paper's schematic figures, drawn from the code so that they cannot drift from it.

- **Fig. 2** (``metric="system"``), the system and simulation setup: the scenario backend, the observations of
  N vehicles, the policy every CAV shares, the proposed actions, the supervisor's T_n-step prediction, the
  executed actions and the learner, labelled from the scenario's constants (:mod:`repro.scenario`) and the
  config in the manifest of the artifact's cached run.
- **Fig. 4** (``metric="network"``, analytic), the network: MA2C's network class (``MA2C.network_class``, the
  one training builds) built for the observation of each road (N = 5 and N = 8 vehicles) and read back: its
  ``nn.Linear`` layers (sizes from their weights, call order from forward hooks), which observation features
  each encoder reads (the gradient of its input), which layer feeds which and through which activation (the
  autograd graph, and the layer inputs compared with the producers' ReLU outputs), which output each head
  gives (logits or V), and the masking step (the logit a masked action gets in a forward pass with a mask).
  A changed layer changes the figure and its CSV.

  Building the network needs torch (its import alone is 1.3-2 s of a 3 s budget), so a fresh ``repro figure 4``
  reads the rows from their memo (:mod:`repro.figures.memo`: keyed by every source file of the package and the
  library versions, so an edited layer is another key).  A process that has imported MA2C's module (a test, a
  notebook) always builds from the class as it is then, patched or not; a class passed in (a stub) is always
  built.
"""

from __future__ import annotations

from repro.experiments import registry
from repro.figures import memo
from repro.figures.style import MODE_TITLES, palette
from repro.runs import RunStatus

METRICS = ("system", "network")
MA2C_MODULE = "repro.algos.ma2c"  # the module of MA2C's network (network_class)
NETWORK_COLUMNS = ["lanes", "n_obs", "kind", "name", "role", "order", "in_features", "out_features", "reads", "inputs",
                   "activation", "value"]
SYSTEM_COLUMNS = ["item", "value"]
# the paper's names of the feature groups (§III-C: "ispresent, position and speed states")
GROUP_NAMES = {("presence",): "ispresent", ("x", "y"): "position", ("vx", "vy"): "speed"}


def build(art: registry.Artifact, budget: str, data_dir):
    """(data frame, render(df, plt)) of a schematic figure."""
    if art.metric == "network":
        return network_frame(), network
    return system_frame(art, budget, data_dir), system


# --- Fig. 4: the network ----------------------------------------------------------------------------------
def network_class():
    """The network MA2C trains (its learner's ``network_class``)."""
    import importlib

    return importlib.import_module(MA2C_MODULE).MA2C.network_class


def network_frame(network_cls=None):
    """One block of rows per road (``lanes``, ``n_obs``): ``input`` (the observation), ``layer`` (every
    ``nn.Linear`` in call order: role encoder / trunk / actor / critic, sizes, the features an encoder
    ``reads``, the layers it takes ``inputs`` from and their ``activation``), ``concat`` (a layer taking several
    layers' outputs), ``mask`` (the logit of a masked action, and its probability after the softmax) and
    ``parameters`` (their number).  MA2C's network by default: from the memo in a process that has not imported
    it (see the module docstring); any other class (a stub) is always built."""
    import pandas as pd

    if network_cls is None and memo.fresh(MA2C_MODULE):
        rows = memo.rows("network", memo.key("network"), lambda: network_rows(network_class()))
    else:
        rows = network_rows(network_cls if network_cls is not None else network_class())
    return pd.DataFrame(rows, columns=NETWORK_COLUMNS)


def network_rows(cls) -> list[dict]:
    """The rows of :func:`network_frame`: ``cls`` built for each road's observation and read back."""
    import torch

    from repro.scenario import LANE_COUNTS, obs_shape

    rows = []
    for lanes in LANE_COUNTS:
        n_obs, _ = obs_shape(lanes)
        net = cls(torch.Generator().manual_seed(0), n_obs=n_obs)
        rows += [{"lanes": lanes, "n_obs": n_obs, **r} for r in describe_network(net, obs_shape(lanes))]
    return rows


def _connected(output, inp) -> bool:
    import torch

    return torch.autograd.grad(output.sum(), inp, retain_graph=True, allow_unused=True)[0] is not None


def describe_network(net, shape: tuple[int, int]) -> list[dict]:
    """The rows of :func:`network_frame` for one network and observation shape (vehicles, features)."""
    import torch
    from torch import nn

    from repro.scenario import N_ACTIONS, OBS_FEATURE_NAMES, SLOWER

    obs = torch.zeros((1, *shape), requires_grad=True)
    mask = torch.ones((1, N_ACTIONS), dtype=torch.bool)
    mask[0, SLOWER] = False  # any one action: the step replaces its logit
    seen = {}  # layer name -> (its input, its output) of the forward pass, in call order

    def keep(name):
        def hook(module, inp, out):
            seen.setdefault(name, (inp[0], out))  # returns None: the output stays
        return hook

    hooks = [m.register_forward_hook(keep(name)) for name, m in net.named_modules() if isinstance(m, nn.Linear)]
    try:
        logits, value = net(obs, mask)
    finally:
        for h in hooks:
            h.remove()
    names = list(seen)  # call order
    modules = dict(net.named_modules())
    reach = {(b, a): _connected(seen[b][0], seen[a][1]) for i, b in enumerate(names) for a in names[:i]}
    rows = [{"kind": "input", "name": "observation", "in_features": shape[0] * shape[1], "out_features": shape[0],
             "reads": " ".join(OBS_FEATURE_NAMES), "value": shape[1]}]
    for order, b in enumerate(names):
        x, _ = seen[b]
        earlier = names[:order]
        # direct producers: connected, and not only through another layer in between
        producers = [a for a in earlier if reach[b, a] and not any(reach[b, c] and reach[c, a] for c in earlier
                                                                     if names.index(c) > names.index(a))]
        outs = [seen[a][1] for a in producers]
        if not producers:
            role = "encoder"
        elif not any(reach.get((c, b), False) for c in names):
            role = "actor" if _connected(logits, seen[b][1]) else "critic" if _connected(value, seen[b][1]) else "head"
        else:
            role = "trunk"
        activation = ""
        if outs:
            joined = torch.cat([torch.relu(o) for o in outs], dim=1)
            activation = "relu" if torch.equal(x, joined) else "none" if torch.equal(x, torch.cat(outs, 1)) else "other"
        reads = ""
        if not producers:  # which observation features the layer's input is made of
            used = torch.zeros(shape[1], dtype=torch.bool)
            for u in range(x.shape[1]):
                g = torch.autograd.grad(x[0, u], obs, retain_graph=True)[0][0]
                used |= (g != 0).any(dim=0)
            reads = " ".join(f for f, u in zip(OBS_FEATURE_NAMES, used.tolist(), strict=True) if u)
        w = modules[b].weight
        if len(producers) > 1:
            rows.append({"kind": "concat", "name": "concat", "role": "concat", "order": order,
                         "in_features": sum(int(o.shape[1]) for o in outs), "out_features": int(x.shape[1]),
                         "inputs": " ".join(producers), "activation": activation})
        rows.append({"kind": "layer", "name": b, "role": role, "order": order, "in_features": int(w.shape[1]),
                     "out_features": int(w.shape[0]), "reads": reads, "inputs": " ".join(producers),
                     "activation": activation})
    free = net(obs)[0]
    probs = torch.softmax(logits, dim=-1)
    rows.append({"kind": "mask", "name": "masked logit", "role": "actor", "value": float(logits[0, SLOWER].detach()),
                 "activation": "unmasked equal" if torch.equal(logits[mask], free[mask]) else "unmasked differ"})
    rows.append({"kind": "mask", "name": "masked probability", "role": "actor",
                 "value": float(probs[0, SLOWER].detach())})
    rows.append({"kind": "parameters", "name": "parameters", "value": sum(p.numel() for p in net.parameters())})
    return rows


def _box(ax, x0, y0, x1, y1, text, color, fontsize=11, **kw):
    from matplotlib.patches import FancyBboxPatch

    ax.add_patch(FancyBboxPatch((x0, y0), x1 - x0, y1 - y0, boxstyle="round,pad=0.25,rounding_size=0.8", fc=color,
                                ec="0.3", lw=1.1, **kw))
    ax.text((x0 + x1) / 2, (y0 + y1) / 2, text, ha="center", va="center", fontsize=fontsize, zorder=4)
    return x0, y0, x1, y1


def _arrow(ax, start, end, text="", color="0.25", style="-|>", rad=0.0, text_offset=(0.0, 0.8), fontsize=10.5,
           **kw):
    ax.annotate("", end, start, arrowprops=dict(arrowstyle=style, color=color, lw=1.5, shrinkA=0, shrinkB=0,
                                                connectionstyle=f"arc3,rad={rad}", mutation_scale=14), zorder=3)
    if text:
        ax.text((start[0] + end[0]) / 2 + text_offset[0], (start[1] + end[1]) / 2 + text_offset[1], text, ha="center",
                va="bottom", fontsize=fontsize, color=color, zorder=5, **kw)


def _path(ax, points, color, text="", text_at=None, fontsize=10.5):
    """A polyline arrow through ``points`` (the head at the last), its label centred at ``text_at``."""
    xs, ys = zip(*points, strict=True)
    ax.plot(xs[:-1], ys[:-1], color=color, lw=1.5, zorder=3, solid_capstyle="butt")
    _arrow(ax, points[-2], points[-1], color=color)
    if text:
        ax.text(*text_at, text, ha="center", va="bottom", fontsize=fontsize, color=color, zorder=5)


def _group_name(reads: str) -> str:
    return GROUP_NAMES.get(tuple(reads.split()), reads)


def network(df, plt):
    """One block diagram per road: the observation split into the encoders' feature groups, the encoders, the
    concatenation, the trunk, the heads, and the policy without and with the action mask."""
    light = {"input": "#eef2f7", "encoder": "#dbe6f4", "concat": "#f1f1f1", "trunk": "#dbe6f4", "actor": "#f6ddd4",
             "critic": "#e3efdc", "out": "#fbf3d5"}
    roads = sorted(df.lanes.unique())
    fig, axes = plt.subplots(len(roads), 1, figsize=(16, 5.4 * len(roads)), squeeze=False)
    for ax, lanes in zip(axes[:, 0], roads, strict=True):
        d = df[df.lanes == lanes]
        layers = d[d.kind == "layer"].set_index("name")
        enc = layers[layers.role == "encoder"].sort_values("order")
        n_obs = int(d.n_obs.iloc[0])
        inp = d[d.kind == "input"].iloc[0]
        ax.set_xlim(0, 100)
        ax.set_ylim(0, 34)
        ax.axis("off")
        _box(ax, 0.5, 4, 10.5, 30, f"observation\n$s_i$\n\n{n_obs} vehicles\n× {int(inp.value)} features\n"
                                     f"({int(inp.in_features)})", light["input"], fontsize=11.5)
        ys = [26 - 9.5 * k for k in range(len(enc))] if len(enc) > 1 else [17]
        for k, (name, r) in enumerate(enc.iterrows()):
            y = ys[k]
            _box(ax, 13.5, y - 3, 25.5, y + 3,
                 f"$s_i^{k + 1}$: {_group_name(r.reads)}\n{r.reads} ({int(r.in_features)})", light["input"],
                 fontsize=10.5)
            _arrow(ax, (10.8, y), (13.2, y))
            _box(ax, 29.5, y - 3, 40, y + 3, f"FC ({int(r.out_features)})\n{name}", light["encoder"])
            _arrow(ax, (25.8, y), (29.2, y))
        concat = d[d.kind == "concat"]
        trunk = layers[layers.role == "trunk"].iloc[0]
        act = {"relu": "ReLU", "none": "", "other": "?"}
        if len(concat):
            c = concat.iloc[0]
            _box(ax, 44, 8, 50.5, 26, f"concat\n({int(c.out_features)})", light["concat"])
            for k in range(len(enc)):
                _arrow(ax, (40.3, ys[k]), (43.7, ys[k] if 8 < ys[k] < 26 else min(max(ys[k], 9), 25)),
                       act[c.activation], text_offset=(0, 0.5), fontsize=9.5)
            trunk_from = 50.8
        else:
            trunk_from = 40.3
        _box(ax, 54.5, 14, 64, 20, f"FC ({int(trunk.out_features)})\n{trunk.name}", light["trunk"])
        _arrow(ax, (trunk_from, 17), (54.2, 17))
        actor = layers[layers.role == "actor"].iloc[0]
        critic = layers[layers.role == "critic"].iloc[0]
        _box(ax, 68.5, 21, 78, 27, f"FC ({int(actor.out_features)})\n{actor.name}: logits", light["actor"])
        _box(ax, 68.5, 6, 78, 12, f"FC ({int(critic.out_features)})\n{critic.name}: V($s_i$)", light["critic"])
        _arrow(ax, (64.3, 18), (68.2, 24), act[actor.activation], text_offset=(-1.2, 0.4), fontsize=9.5)
        _arrow(ax, (64.3, 16), (68.2, 9), act[critic.activation], text_offset=(-1.2, -2.2), fontsize=9.5)
        masked = d[(d.kind == "mask") & (d.name == "masked logit")].iloc[0]
        prob = d[(d.kind == "mask") & (d.name == "masked probability")].iloc[0]
        _box(ax, 82, 28, 99.5, 33, "w/o masking: softmax\n→ π($a_i$ | $s_i$) over all actions", light["out"],
             fontsize=10.5)
        _box(ax, 82, 12.5, 99.5, 22.5, f"w/ masking: logit of an\ninvalid action := {masked.value:.0e}\n→ softmax: "
                                       f"π = {prob.value:g} for it", light["out"], fontsize=10.5)
        _box(ax, 82, 3, 99.5, 9, "action mask $m_i$ from the env\n(1 = valid, 0 = invalid)", "white", fontsize=10)
        _arrow(ax, (78.3, 25), (81.7, 30))
        _arrow(ax, (78.3, 23.5), (81.7, 19))
        _arrow(ax, (90.75, 9.3), (90.75, 12.2))
        params = int(d[d.kind == "parameters"].value.iloc[0])
        ax.set_title(f"({'ab'[roads.index(lanes)]}) {lanes} through lane{'s' if lanes > 1 else ''}: N = {n_obs} "
                     f"observed vehicles; {params:,} parameters", fontsize=13, loc="left")
    fig.tight_layout()
    return fig


# --- Fig. 2: the system -----------------------------------------------------------------------------------
def system_frame(art: registry.Artifact, budget: str, data_dir):
    """The items the schematic prints, each with its value: the run, its config (algorithm, mode, lanes,
    backend, T_n, reward, stored action) and what follows from it with the scenario's constants (clock,
    observation, actions, densities, the prediction's length)."""
    import pandas as pd

    from repro import scenario
    from repro.algos.config import config_class, from_manifest
    from repro.experiments.results import find_runs

    found = find_runs(art, budget, data_dir, allow_partial=False, need=RunStatus.TRAINED)
    rec = next(iter(found.records.values()))[0]
    cfg = from_manifest(config_class(rec.config["algo"]), rec.config)  # the run's config, defaults filled in
    lanes = cfg.task.lanes
    n_obs, n_features = scenario.obs_shape(lanes)
    (c0, c1), (h0, h1) = scenario.DENSITY_BY_LANES[lanes][cfg.mode]
    tn = cfg.tn
    items = {
        "run": rec.run_id, "algo": cfg.algo, "mode": cfg.mode, "lanes": lanes, "backend": cfg.backend, "tn": tn,
        "supervisor_mode": getattr(cfg, "supervisor_mode", "paper"), "reward": cfg.reward, "w_c": cfg.w_c,
        "stored_action": getattr(cfg, "stored_action", "executed"), "sim_frequency_hz": scenario.SIM_FREQUENCY,
        "policy_frequency_hz": scenario.POLICY_FREQUENCY, "substeps": scenario.SUBSTEPS,
        "prediction_substeps": None if tn is None else scenario.SUBSTEPS * tn,
        "prediction_s": None if tn is None else tn / scenario.POLICY_FREQUENCY,
        "policy_steps": scenario.POLICY_STEPS, "n_obs": n_obs, "obs_features": n_features,
        "features": " ".join(scenario.OBS_FEATURE_NAMES), "n_actions": scenario.N_ACTIONS,
        "actions": " ".join(scenario.ACTION_NAMES), "cav_min": c0, "cav_max": c1, "hdv_min": h0, "hdv_max": h1,
    }
    return pd.DataFrame({"item": list(items), "value": [str(v) for v in items.values()]}, columns=SYSTEM_COLUMNS)


BACKEND_NAMES = {"fast": "fast backend (numba)", "highway": "highway-env 1.12.1"}


def system(df, plt):
    """Boxes and arrows: backend -> observations -> shared policy -> proposed actions -> supervisor -> executed
    actions -> backend, and the learner updating the policy from the stored transitions."""
    v = dict(zip(df["item"], df["value"], strict=True))
    colors = palette()
    tn, n_cav = v["tn"], int(v["cav_max"])
    fig, ax = plt.subplots(figsize=(16, 7.6))
    ax.set_xlim(0, 100)
    ax.axis("off")
    lanes = int(v["lanes"])
    _box(ax, 0.5, 3, 21, 45,
         f"scenario: {BACKEND_NAMES.get(v['backend'], v['backend'])}\n\non-ramp merge, {lanes} through "
         f"lane{'s' if lanes > 1 else ''}\n{MODE_TITLES[v['mode']]}: {v['cav_min']}-{v['cav_max']} CAVs, "
         f"{v['hdv_min']}-{v['hdv_max']} HDVs\n\nHDVs: IDM + MOBIL\nCAVs: meta-action → PID\n(steering, throttle)\n"
         f"kinematic bicycle model\n\nsimulation {v['sim_frequency_hz']} Hz\n(dt = 1/{v['sim_frequency_hz']} s)\n"
         f"episode: {v['policy_steps']} policy steps", "#eef2f7", fontsize=11.5)
    features = ", ".join(v["features"].split())
    _box(ax, 25.5, 29, 42, 45, f"observation $s_i$ of each CAV:\nN = {v['n_obs']} vehicles (ego +\n"
                              f"{int(v['n_obs']) - 1} nearest) × {v['obs_features']}\n({features})\n"
                              f"+ action mask $m_i$ ({v['n_actions']})", "#f1f1f1", fontsize=11)
    # the shared policy: one box per CAV, the same parameters theta
    for k, label in enumerate(("CAV 1", "CAV 2", f"CAV n (n ≤ {n_cav})")):
        y0 = 40.5 - 5.2 * k
        _box(ax, 46.5 + 0.6 * k, y0 - 4.2, 60 + 0.6 * k, y0, f"{label}: π$_θ$($a_i$ | $s_i$, $m_i$)", "#dbe6f4",
             fontsize=10.5)
    ax.text(53.9, 23.2, f"one policy, shared by every CAV ({v['algo'].upper()})", ha="center", va="top", fontsize=10.5)
    actions = "\n".join(v["actions"].split())
    _box(ax, 65, 27, 78, 45, f"proposed $a_i$\n(one of {v['n_actions']}):\n{actions}", "#fbf3d5", fontsize=10.5)
    if tn == "None":
        sup = "no safety supervisor:\nthe proposals are executed"
    else:
        sup = (f"priority-based safety supervisor (Algorithm 1, {v['supervisor_mode']} mode)\n"
               f"priority $p = p_m + p_d + p_h + σ$, checked highest first\n"
               f"predicts $T_n$ = {tn} policy steps = {v['prediction_substeps']} sub-steps "
               f"({float(v['prediction_s']):g} s)\nwith the simulator's dynamics (HDVs: IDM + MOBIL, noisy)\n"
               f"a conflicting $a_i$ → the valid action of max min-margin (Eq. 11)")
    _box(ax, 40, 4, 78, 19.5, sup, "#f6ddd4", fontsize=11)
    proposed = v["stored_action"] == "proposed"
    stored = "proposed $a_i$" if proposed else "executed $a′_i$"
    _box(ax, 83, 27, 99.5, 45, f"learner ({v['algo'].upper()})\n\none update per episode\nfrom every CAV's\n"
                               f"($s_i$, {stored}, $r_i$)\n{v['reward']} reward, $w_c$ = {float(v['w_c']):g}",
         "#e3efdc", fontsize=11)
    _arrow(ax, (21.3, 38), (25.2, 38), "$s_i$, $m_i$", text_offset=(0, 0.6))
    _arrow(ax, (42.3, 38), (46.2, 38))
    _arrow(ax, (60.3, 38), (64.7, 38))
    _arrow(ax, (71.5, 26.7), (71.5, 19.8), "$a_i$", text_offset=(1.5, -0.6))
    _arrow(ax, (39.7, 11.5), (21.3, 11.5), f"executed $a′_i$, each held {v['substeps']} sub-steps\n"
                                           f"(control {v['policy_frequency_hz']} Hz)", text_offset=(0, 0.6))
    green = colors[2]
    if proposed:
        _arrow(ax, (78.3, 38), (82.7, 38), "$a_i$", color=green, text_offset=(0, 0.5))
    else:
        _path(ax, [(78.3, 8), (86, 8), (86, 26.7)], green, "$a′_i$", (82, 8.5))
    _path(ax, [(10.75, 2.7), (10.75, 1.2), (93, 1.2), (93, 26.7)], green, "rewards $r_i$, one per CAV and step",
          (60, 1.6))
    _path(ax, [(91.25, 45.3), (91.25, 48.5), (53.3, 48.5), (53.3, 40.8)], green, "update θ", (72, 48.9))
    ax.set_ylim(0, 50.5)
    fig.tight_layout()
    return fig
