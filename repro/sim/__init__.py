"""The on-ramp merge scenario: road -> vehicles -> env, on two backends with the same dynamics.

- ``road``: the lane table (data: no numba), ``road_kernels``: the analytic lane geometry on it (numba);
- ``rules``: collision test, headway, neighbour slots, reward, mask, observation (one definition each);
- ``scene``: ``Scene`` / ``VehicleSpec`` and the seeded scene sampler;
- ``state``: ``TrafficState``, the vehicles as arrays (what the supervisor predicts from);
- ``env``: the episode logic both backends share, and the ``Supervisor`` interface an env is given;
- ``highway``: the reference backend, highway-env 1.12.1 subclassed to the authors' dynamics;
- ``fast``: the same dynamics on arrays, compiled with numba (default backend, batched API);
- ``make_env`` (here): an env of either backend.  An env with the safety supervisor is composed one layer
  up, by :func:`repro.envs.make_env` (the scenario does not import the supervisor).

Importing the package compiles nothing: the env (and with it the numba kernels) is imported when first used
(``repro.sim.MergeEnv``, :func:`make_env`), so a reader of the road's geometry (``repro.sim.road``) or of a scene
loads no numba.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from repro.scenario import POLICY_STEPS
from repro.sim import road
from repro.sim.scene import MODES, Scene, VehicleSpec, sample_scene

if TYPE_CHECKING:
    from repro.sim.env import MergeEnv

_FROM_ENV = ("MergeEnv", "RewardWeights", "Supervisor")


def __getattr__(name: str):
    if name in _FROM_ENV:
        from repro.sim import env

        return getattr(env, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_env(mode: str = "easy", backend: str = "fast", lanes: int = 1, **config) -> MergeEnv:
    """The merge scenario on the ``fast`` (numba, default) or ``highway`` (highway-env 1.12.1) backend,
    with ``lanes`` through lanes (1: the paper's main scenario; 2: the multiple through-lane case of
    §V-G, DECISIONS.md §6).

    ``config``: ``reward`` ("local" | "global"), ``w_c``, ``w_s``, ``w_h``, ``w_m``, ``w_l`` (lane-change
    cost; None = 0 for one through lane, 2 for two), ``supervisor`` (a :class:`Supervisor` object, None =
    off), ``seed``, ``render_mode``.
    """
    road.road_spec(lanes)  # ValueError for an unbuilt lane count
    if backend == "fast":
        from repro.sim.fast import FastMergeEnv

        return FastMergeEnv(mode, lanes=lanes, **config)
    if backend == "highway":
        from repro.sim.highway import HighwayMergeEnv

        return HighwayMergeEnv(mode, lanes=lanes, **config)
    raise ValueError(f"unknown backend {backend!r}; choose 'fast' or 'highway'")


def make_vec_env(n_envs: int, mode: str = "easy", **config):
    """``n_envs`` independent scenes stepped in one compiled call (fast backend)."""
    from repro.sim.fast import FastVecEnv

    return FastVecEnv(n_envs, mode, **config)


def _register() -> None:
    import gymnasium

    if "repro/Merge-v0" not in gymnasium.registry:
        gymnasium.register(id="repro/Merge-v0", entry_point="repro.sim.gym_env:MergeGymEnv")


_register()

__all__ = ["MODES", "POLICY_STEPS", "MergeEnv", "RewardWeights", "Scene", "Supervisor", "VehicleSpec", "make_env",
           "make_vec_env", "sample_scene"]
