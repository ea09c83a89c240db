"""Merge envs with their safety supervisor: the one place the scenario (:mod:`repro.sim`) and the supervisor
(:mod:`repro.safety`) are put together, one layer above both (the scenario does not import the supervisor;
the supervisor reads the env through the interface the scenario declares, :class:`repro.sim.env.Supervisor`).

Every env of a run -- training, its evaluations, the test and the power test, the replays, a policy tested
under another horizon, ``repro rollout``, the supervisor benchmark, the notebooks -- is built here, from its
:class:`repro.task.Task`.
"""

from __future__ import annotations

from repro import sim
from repro.safety import make_supervisor
from repro.scenario import POLICY_STEPS
from repro.task import FIELDS, Task


def make_env(task: Task | str | None = None, **options) -> sim.MergeEnv:
    """The merge scenario of ``task`` (:class:`repro.task.Task`: mode, lanes, reward weights, backend, the safety
    supervisor's horizon ``tn`` and ``supervisor_mode``) on :func:`repro.sim.make_env`.

    ``options``: the scenario's own (``seed``, ``render_mode``, the weights ``w_s``, ``w_h``, ``w_m``).  For
    interactive use a mode names the task and the task's fields come as keywords: ``make_env("hard", tn=8)``
    is ``make_env(Task(mode="hard", tn=8))`` (no task: Easy, no supervisor)."""
    if not isinstance(task, Task):
        fields = {k: options.pop(k) for k in FIELDS if k in options}
        task = Task(**{"mode": "easy" if task is None else task, **fields})
    elif set(FIELDS) & options.keys():
        raise ValueError(f"make_env(task, ...): {', '.join(sorted(set(FIELDS) & options.keys()))} belong to the task "
                         "(task.replace(...))")
    return sim.make_env(task.mode, backend=task.backend, lanes=task.lanes, reward=task.reward, w_c=task.w_c,
                        w_l=task.w_l, supervisor=make_supervisor(task.tn, task.supervisor_mode), **options)


def parallel_env(task: Task | str | None = None, max_cycles: int = POLICY_STEPS, **options):
    """The merge scenario of ``task`` (as :func:`make_env`'s, e.g. ``parallel_env("hard", tn=8)``) as a
    PettingZoo ``ParallelEnv`` (:class:`repro.sim.pettingzoo_env.MergeParallelEnv`; ``max_cycles`` < 100
    truncates its episodes)."""
    from repro.sim.pettingzoo_env import MergeParallelEnv  # PettingZoo is imported only for its users

    return MergeParallelEnv(make_env(task, **options), max_cycles=max_cycles)
