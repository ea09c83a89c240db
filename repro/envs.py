"""Merge envs with their safety supervisor: the one place the scenario (:mod:`repro.sim`) and the supervisor
(:mod:`repro.safety`) are put together, one layer above both (the scenario does not import the supervisor;
the supervisor reads the env through the interface the scenario declares, :class:`repro.sim.env.Supervisor`).

Everything that builds an env for a supervisor horizon ``tn`` -- training, evaluation, the replays, the CLI,
the benchmarks, the notebooks -- builds it here.
"""

from __future__ import annotations

from repro import sim
from repro.safety import make_supervisor
from repro.scenario import POLICY_STEPS


def make_env(mode: str = "easy", backend: str = "fast", lanes: int = 1, tn: int | None = None,
             supervisor_mode: str = "paper", **config) -> sim.MergeEnv:
    """The merge scenario (:func:`repro.sim.make_env`: ``mode``, ``backend``, ``lanes`` and ``config``:
    ``reward``, ``w_c``, ``w_s``, ``w_h``, ``w_m``, ``w_l``, ``seed``, ``render_mode``) with the safety
    supervisor of horizon ``tn`` policy steps (None = off) in ``supervisor_mode`` "paper" (the default) or
    "legacy" (the authors' code)."""
    return sim.make_env(mode, backend=backend, lanes=lanes, supervisor=make_supervisor(tn, supervisor_mode),
                        **config)


def parallel_env(mode: str = "easy", lanes: int = 1, tn: int | None = None, max_cycles: int = POLICY_STEPS,
                 **config):
    """The merge scenario of traffic density ``mode`` on the road with ``lanes`` through lanes, with the
    safety supervisor of horizon ``tn`` policy steps (None = off), as a PettingZoo ``ParallelEnv``
    (:class:`repro.sim.pettingzoo_env.MergeParallelEnv`; ``max_cycles`` < 100 truncates its episodes).
    ``config`` as :func:`make_env`'s: ``supervisor_mode``, ``reward``, ``backend``, ``render_mode``, ``seed``,
    reward weights."""
    from repro.sim.pettingzoo_env import MergeParallelEnv  # PettingZoo is imported only for its users

    return MergeParallelEnv(make_env(mode, lanes=lanes, tn=tn, **config), max_cycles=max_cycles)
