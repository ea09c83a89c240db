"""The schematic figures drawn from the code: Fig. 4 from MA2C's network class (a changed layer changes it), Fig. 2
labelled from a cached run's config and the scenario's constants."""

import dataclasses
from pathlib import Path

import pandas as pd
import pytest
import torch

from repro import figures, scenario
from repro.algos import ma2c
from repro.algos.nets import MASKED_LOGIT, linear
from repro.experiments import registry
from repro.experiments.cache import Cache
from repro.figures import schematics

DATA = Path(__file__).resolve().parents[2] / "data"


def test_fig4_sizes_are_the_modules_parameter_shapes(drawn_texts):
    df = schematics.network_frame()
    assert list(df.columns) == schematics.NETWORK_COLUMNS
    assert sorted(df.lanes.unique()) == list(scenario.LANE_COUNTS)
    for lanes, d in df.groupby("lanes"):
        n_obs = scenario.obs_shape(lanes)[0]
        assert (d.n_obs == n_obs).all()
        net = ma2c.ActorCritic(n_obs=n_obs)
        layers = d[d.kind == "layer"].set_index("name")
        assert set(layers.index) == {n for n, m in net.named_modules() if isinstance(m, torch.nn.Linear)}
        for name, r in layers.iterrows():
            assert (r.out_features, r.in_features) == tuple(getattr(net, name).weight.shape), name
        assert layers.role.to_dict() == {"presence": "encoder", "positions": "encoder", "speeds": "encoder",
                                         "trunk": "trunk", "actor": "actor", "critic": "critic"}
        assert layers.reads[["presence", "positions", "speeds"]].tolist() == ["presence", "x y", "vx vy"]
        assert layers.inputs.trunk == "presence positions speeds" and layers.inputs.actor == "trunk"
        assert (layers.activation[["trunk", "actor", "critic"]] == "relu").all()
        concat = d[d.kind == "concat"].iloc[0]
        assert concat.in_features == concat.out_features == layers.in_features.trunk == 160
        mask = d[d.kind == "mask"].set_index("name")
        assert mask.value["masked logit"] == MASKED_LOGIT and mask.value["masked probability"] == 0.0
        assert d[d.kind == "parameters"].value.iloc[0] == sum(p.numel() for p in net.parameters())
        # the figure prints these sizes
        texts = drawn_texts(schematics.network, df)
        for name, r in layers.iterrows():
            assert f"FC ({int(r.out_features)})\n{name}" in texts
        assert f"concat\n({int(concat.out_features)})" in texts and f"{n_obs} vehicles\n× 5 features" in texts
        assert f"N = {n_obs} observed vehicles" in texts and f":= {MASKED_LOGIT:.0e}" in texts


class WiderPresence(ma2c.ActorCritic):
    """A network with another presence encoder (48) and a trunk sized to it."""

    def __init__(self, generator=None, n_obs: int = 5):
        super().__init__(generator, n_obs)
        g = torch.Generator().manual_seed(1)
        self.presence = linear(n_obs, 48, g)
        self.trunk = linear(176, 128, g)


def test_fig4_follows_a_changed_layer(tmp_path, monkeypatch):
    figures.figure(4, out=tmp_path / "before")
    monkeypatch.setattr(ma2c.MA2C, "network_class", WiderPresence)
    figures.figure(4, out=tmp_path / "after")
    before, after = (pd.read_csv(tmp_path / d / "fig04.csv") for d in ("before", "after"))
    assert not before.equals(after)
    for d, presence, concat in ((before, 32, 160), (after, 48, 176)):
        layers = d[d.kind == "layer"].set_index(["lanes", "name"])
        assert (layers.xs("presence", level="name").out_features == presence).all()
        assert (layers.xs("trunk", level="name").in_features == concat).all()
        assert (d[d.kind == "concat"].out_features == concat).all()


def test_fig4_is_analytic_and_listed():
    art = registry.get(4)
    assert art.source == "analytic" and art.metric == "network" and not art.specs()
    status = {s.id: s.status for s in figures.figure_list("full", DATA)}
    assert status["fig4"] == "analytic"


def cached(spec):
    rec = Cache(DATA).find(spec)
    if rec is None:
        pytest.skip(f"{spec.name} is not cached in data/")
    return rec


def test_fig2_is_labelled_from_the_runs_config(tmp_path, drawn_texts):
    art = registry.get(2)
    rec = cached(art.specs()[0])
    figures.figure(2, out=tmp_path, data_dir=DATA)
    df = pd.read_csv(tmp_path / "fig02.csv", keep_default_na=False)
    v = dict(zip(df["item"], df["value"].astype(str), strict=True))
    cfg = rec.config
    assert v["run"] == rec.run_id and v["tn"] == str(cfg["tn"]) and v["mode"] == cfg["mode"]
    assert v["backend"] == cfg["backend"] and v["stored_action"] == cfg.get("stored_action", "proposed")
    assert v["sim_frequency_hz"] == str(scenario.SIM_FREQUENCY) and v["substeps"] == str(scenario.SUBSTEPS)
    assert v["prediction_substeps"] == str(scenario.SUBSTEPS * cfg["tn"])
    assert v["n_obs"] == str(scenario.obs_shape(cfg.get("lanes", 1))[0])
    texts = drawn_texts(schematics.system, df)
    for snippet in (f"$T_n$ = {cfg['tn']} policy steps = {3 * cfg['tn']} sub-steps", "simulation 15 Hz",
                    "N = 5 vehicles", "control 5 Hz", "Hard: 4-6 CAVs, 3-5 HDVs", "proposed $a_i$, $r_i$"):
        assert snippet in texts, snippet


def test_fig2_follows_another_run(drawn_texts):
    """Two through lanes, Medium: the labels change with the run (N = 8, the densities of two lanes)."""
    spec = registry.bs("medium", 0, tn=8, lanes=2)
    cached(spec)
    art = dataclasses.replace(registry.get(2), groups=(registry.Group("medium", "bs + T_n=8", (spec,)),))
    df = schematics.system_frame(art, "full", DATA)
    texts = drawn_texts(schematics.system, df)
    (c0, c1), (h0, h1) = scenario.DENSITY_BY_LANES[2]["medium"]
    assert "N = 8 vehicles" in texts and f"Medium: {c0}-{c1} CAVs, {h0}-{h1} HDVs" in texts
    assert "2 through lanes" in texts


# --- Fig. 4's memo (repro.figures.memo; its rules: tests/figures/test_fig_memo.py) --------------------------------
def test_fig4_memo_hit_equals_the_computation(tmp_path, monkeypatch):
    from repro.figures import memo

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    fresh = schematics.network_frame(ma2c.MA2C.network_class).to_csv(index=False, float_format="%.6f")
    monkeypatch.setattr(memo, "fresh", lambda *modules: True)  # as in a process that has not imported MA2C
    assert schematics.network_frame().to_csv(index=False, float_format="%.6f") == fresh  # a miss: memo written
    assert memo.path("network", memo.key("network")).is_file()
    monkeypatch.setattr(schematics, "network_rows", lambda cls: pytest.fail("a memo hit must not build the network"))
    assert schematics.network_frame().to_csv(index=False, float_format="%.6f") == fresh  # a hit: the same bytes


@pytest.mark.slow
def test_fig4_fresh_process_hits_the_memo_without_torch(tmp_path):
    """`repro figure 4` twice in fresh processes: the first builds the network and writes the memo, the second
    reads it without importing torch; both write the committed CSV's bytes.  On one core (the frame is then built
    in the process itself, not in a forked child, so the process's own imports tell)."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache")}
    code = ("import os, sys; os.sched_setaffinity(0, {min(os.sched_getaffinity(0))}); "
            "from repro.figures import figure; figure(4, out=sys.argv[1]); print('torch' in sys.modules)")
    imported = []
    for k in range(2):
        out = subprocess.run([sys.executable, "-c", code, str(tmp_path / str(k))], env=env, check=True,
                             capture_output=True, text=True).stdout.split()
        imported.append(out[-1])
    assert imported == ["True", "False"]
    committed = (DATA.parent / "paper_figures" / "fig04.csv").read_bytes()
    assert (tmp_path / "0" / "fig04.csv").read_bytes() == (tmp_path / "1" / "fig04.csv").read_bytes() == committed
