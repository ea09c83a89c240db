"""One episode (scripted, or a trained policy's) written as a CSV of per-step vehicle states: the common
currency for comparing backends and for looking at what the dynamics do.

Columns: ``step, vehicle, kind, x, y, heading, speed, lane, crashed, action, reward``.  Step 0 is the
initial scene (no action, no reward); row ``t >= 1`` is the state after policy step ``t`` with the
action the CAV executed at that step and its per-agent reward; HDV rows leave ``action`` and
``reward`` empty.  Floats are written with ``repr`` (round-trip exact), lanes as ``from-to-id``.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from repro import runs
from repro.sim import road, rules

COLUMNS = ("step", "vehicle", "kind", "x", "y", "heading", "speed", "lane", "crashed", "action", "reward")
POLICIES = ("idle", "random")


def _rows(step: int, env, actions=None, rewards=None):
    x, y, h, v, lane, crashed, is_cav, _ = env.arrays()
    for i in range(env.n):
        cav = bool(is_cav[i])
        yield (step, i, "cav" if cav else "hdv", repr(float(x[i])), repr(float(y[i])), repr(float(h[i])),
               repr(float(v[i])), "-".join(map(str, road.LANE_TABLE[int(lane[i])].index)), int(crashed[i]),
               int(actions[i]) if cav and actions is not None else "",
               repr(float(rewards[i])) if cav and rewards is not None else "")


def actor(policy, seed: int):
    """``act(obs, info) -> actions`` of a policy: ``"idle"`` (every CAV always IDLE), ``"random"`` (each
    CAV uniform over its valid actions under the mask, drawn from ``np.random.default_rng(seed)``), or a
    callable ``act(obs, info)`` returned as it is (e.g. a trained run's, ``repro.experiments.replay``)."""
    if callable(policy):
        return policy
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; choose one of {', '.join(POLICIES)}")
    if policy == "idle":
        return lambda obs, info: np.full(obs.shape[0], rules.IDLE, np.int64)
    rng = np.random.default_rng(seed)

    def random_valid(obs, info):
        actions = np.empty(obs.shape[0], np.int64)
        for i, mask in enumerate(info["action_mask"]):
            valid = np.flatnonzero(mask)
            actions[i] = valid[rng.integers(valid.size)]
        return actions

    return random_valid


def rollout(env, seed: int, policy, out: Path) -> Path:
    """Run one episode of the merge env ``env`` (a ``MergeEnv``, any backend, with or without its supervisor;
    scene drawn with ``seed``) under ``policy`` (see :func:`actor`), write it to ``out`` and close the env.  The
    file is written atomically (repro.runs.atomic_write_text).
    """
    act = actor(policy, seed)
    out = Path(out)
    obs, info = env.reset(seed=seed)
    rows = list(_rows(0, env))
    done = False
    while not done:
        obs, _, done, _, info = env.step(act(obs, info))
        rows.extend(_rows(env.steps, env, info["executed_actions"], info["agent_rewards"]))
    env.close()

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\r\n")  # csv's default line ending, as the file always had
    writer.writerow(COLUMNS)
    writer.writerows(rows)
    return runs.atomic_write_text(out, buf.getvalue())
