"""The on-ramp merge scenario: road -> vehicles -> env, on two backends with the same dynamics.

- ``road``: lane table and analytic lane geometry;
- ``rules``: collision test, headway, neighbour slots, reward, mask, observation (one definition each);
- ``scene``: ``Scene`` / ``VehicleSpec`` and the seeded scene sampler;
- ``env``: the episode logic both backends share, and ``make_env``;
- ``highway``: the reference backend, highway-env 1.12.1 subclassed to the authors' dynamics;
- ``fast``: the same dynamics on arrays, compiled with numba (default backend, batched API).
"""

from repro.sim.env import POLICY_STEPS, MergeEnv, RewardWeights, make_env
from repro.sim.scene import MODES, Scene, VehicleSpec, sample_scene


def make_vec_env(n_envs: int, mode: str = "easy", **config):
    """``n_envs`` independent scenes stepped in one compiled call (fast backend)."""
    from repro.sim.fast import FastVecEnv

    return FastVecEnv(n_envs, mode, **config)


def _register() -> None:
    import gymnasium

    if "repro/Merge-v0" not in gymnasium.registry:
        gymnasium.register(id="repro/Merge-v0", entry_point="repro.sim.gym_env:MergeGymEnv")


_register()

__all__ = ["MODES", "POLICY_STEPS", "MergeEnv", "RewardWeights", "Scene", "VehicleSpec", "make_env",
           "make_vec_env", "sample_scene"]
