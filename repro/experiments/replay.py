"""A cached run's policy driving an episode again: for ``repro rollout --policy``, the scene figures
(Fig. 1, Fig. 5) and the notebooks.

:class:`PolicyActor` is the ``act(obs, info)`` callable of :func:`repro.sim.video.record_episode` and
:func:`repro.sim.rollout.rollout`: actions sampled from the run's policy with one block of
``(POLICY_STEPS, n_cav)`` uniforms per episode, drawn at its first step, exactly as
:func:`repro.algos.evaluate.run_episode` does.  So with the test stream positioned at a test episode
(:func:`test_episode`), the replay is that episode of the run's ``test.csv``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

from repro import algorithms, runs
from repro.algos.config import config_class, from_manifest
from repro.protocol import STREAM_TEST
from repro.scenario import POLICY_STEPS

STREAM_ROLLOUT = 4  # policy stream of `repro rollout --policy` episodes (evaluate's streams are 0-3)


@dataclass
class CachedRun:
    """A trained run: its directory, config and acting policy (``act(obs, mask, u)``, loaded on first use:
    a replay from the run's action log never needs it, nor torch)."""

    path: Path
    cfg: object

    @functools.cached_property
    def policy(self):
        runs.check_model(self.path)  # a damaged model.pt: one line naming it, not torch's traceback
        return algorithms.get(self.cfg.algo).policy_entry()(self.path / runs.MODEL)

    @property
    def task(self):
        """What the run trained and was tested on (:class:`repro.task.Task`; its env: ``repro.envs.make_env``)."""
        return self.cfg.task

    @property
    def lanes(self) -> int:
        return self.task.lanes

    def make_env(self, **options):
        """The run's env, ``repro.envs.make_env(self.task, **options)`` (``options``: the scenario's own, e.g.
        ``render_mode``; another task: ``make_env(run.task.replace(...))``)."""
        from repro.envs import make_env

        return make_env(self.task, **options)


def load_run(run_dir: Path | str) -> CachedRun:
    """The run in ``run_dir`` (ValueError if it is not a trained run of a policy-based algorithm)."""
    run_dir = Path(run_dir)
    manifest = runs.read_manifest(run_dir)
    if manifest is None or not runs.is_trained(run_dir):
        raise ValueError(f"{run_dir} is not a trained run directory (needs manifest.json and model.pt)")
    algo = algorithms.get(manifest["config"]["algo"])
    if not algo.policy:
        raise ValueError(f"{run_dir}: a {algo.name} run has no policy network to act with")
    return CachedRun(run_dir, from_manifest(config_class(algo.name), manifest["config"]))


class PolicyActor:
    """``act(obs, info) -> actions``: the policy sampled with uniforms from ``generator`` (a fresh block of
    ``(POLICY_STEPS, n_cav)`` float64 at each episode's first step, row ``info["step"]`` at each step)."""

    def __init__(self, policy, generator):
        self.policy, self.generator = policy, generator
        self.u = None

    def __call__(self, obs, info):
        import torch

        if info["step"] == 0:
            self.u = torch.rand((POLICY_STEPS, obs.shape[0]), generator=self.generator,
                                dtype=torch.float64).numpy()
        return self.policy.act(obs, info["action_mask"], self.u[info["step"]])


def rollout_actor(run: CachedRun, seed: int) -> PolicyActor:
    """The actor of ``repro rollout --policy``: uniforms from ``SeedSequence([run seed, STREAM_ROLLOUT,
    episode seed])``, so the same (run, seed) gives the same episode."""
    from repro.algos.evaluate import policy_generator

    return PolicyActor(run.policy, policy_generator(run.cfg.seed, STREAM_ROLLOUT, seed))


def test_episode(run: CachedRun, index: int) -> tuple[int, PolicyActor]:
    """(env seed, actor) of the run's ``index``-th final-test episode: the test stream advanced past the
    uniform blocks of the episodes before it (their CAV counts from test.csv)."""
    import torch

    from repro.algos import evaluate

    test = runs.read_run_csv(run.path, runs.TEST_CSV)
    if not 0 <= index < len(test):
        raise ValueError(f"{run.path.name}: no test episode {index} (test.csv has {len(test)})")
    generator = evaluate.policy_generator(run.cfg.seed, STREAM_TEST)
    for n_cav in test["n_cav"].iloc[:index]:
        torch.rand((POLICY_STEPS, int(n_cav)), generator=generator, dtype=torch.float64)
    return int(test["seed"].iloc[index]), PolicyActor(run.policy, generator)


@dataclass
class PreStep:
    """What a policy step starts from: the traffic state, the previous executed actions and the
    environment generator's state (the supervisor's random draws come from it)."""

    state: object  # repro.sim.state.TrafficState (a copy)
    last_executed: object
    rng_state: dict


def replay_test_episode(run: CachedRun, index: int, on_step) -> dict:
    """Play the run's ``index``-th final-test episode again, calling ``on_step(env, pre, info)`` after the
    reset (``pre`` None) and after every step (``pre``: the :class:`PreStep` it started from, ``info`` its
    info).  Returns test.csv's row of the episode after checking that the replay scored the same return
    (RuntimeError otherwise).

    The actions come from the episode's action log when the run has one (:func:`action_log_path`), else from
    the policy with the test stream, and the log is written after the check: the scene figures then replay
    without torch.  The check holds either way, so a log that is not the policy's proposals is refused."""
    import copy

    import numpy as np

    test = runs.read_run_csv(run.path, runs.TEST_CSV)
    log = action_log_path(run.path, index)
    if log.is_file():
        if not 0 <= index < len(test):  # test_episode's check, for the path that does not call it
            raise ValueError(f"{run.path.name}: no test episode {index} (test.csv has {len(test)})")
        seed, act = int(test["seed"].iloc[index]), LoggedActor(read_action_log(log))
    else:
        seed, policy_act = test_episode(run, index)
        act = RecordingActor(policy_act)
    env = run.make_env()
    obs, info = env.reset(seed=seed)
    on_step(env, None, info)
    total, done = 0.0, False
    while not done:
        pre = PreStep(env.traffic_state().clone(), np.asarray(env.last_executed).copy(),
                      copy.deepcopy(env.rng.bit_generator.state))
        obs, _, terminated, truncated, info = env.step(act(obs, info))
        total += info["global_reward"]
        on_step(env, pre, info)
        done = terminated or truncated
    env.close()
    row = test.iloc[index]
    if abs(float(row["return"]) - total) > 1e-9:
        raise RuntimeError(f"{run.path.name}: the replay of test episode {index} (seed {seed}) returned {total!r}, "
                           f"test.csv says {float(row['return'])!r}"
                           + (f" (its action log {log} is not the policy's)" if log.is_file() else ""))
    if isinstance(act, RecordingActor):
        write_action_log(log, act.actions)
    return row.to_dict()


# --- action logs: the policy's proposals of a replayed test episode ------------------------------------------
ACTION_LOG_DIR = "test_actions"  # in the run directory; one <index>.csv per replayed final-test episode


def action_log_path(run_dir: Path, index: int) -> Path:
    return Path(run_dir) / ACTION_LOG_DIR / f"{index}.csv"


def write_action_log(path: Path, actions: list) -> Path:
    """One row per policy step: the step and every CAV's proposed action (integers, so the bytes are exact)."""
    n = len(actions[0]) if actions else 0
    lines = [",".join(["step", *(f"cav_{i}" for i in range(n))])]
    lines += [",".join([str(t), *(str(int(a)) for a in row)]) for t, row in enumerate(actions)]
    path.parent.mkdir(parents=True, exist_ok=True)
    return runs.atomic_write_text(path, "\n".join(lines) + "\n")


def read_action_log(path: Path):
    import numpy as np

    from repro.errors import DamagedFileError

    rows = [line.split(",") for line in Path(path).read_text().splitlines()]
    try:
        actions = np.array([[int(v) for v in r[1:]] for r in rows[1:]], dtype=np.int64).reshape(len(rows) - 1, -1)
        ok = rows[0][0] == "step" and [int(r[0]) for r in rows[1:]] == list(range(len(rows) - 1))
    except (ValueError, IndexError):
        ok = False
    if not ok:
        raise DamagedFileError(path, "not an action log: a 'step,cav_0,...' header, one row per step",
                               "delete it to replay from the policy")
    return actions


class LoggedActor:
    """``act(obs, info)`` playing an action log's row ``info["step"]``."""

    def __init__(self, actions):
        self.actions = actions

    def __call__(self, obs, info):
        return self.actions[info["step"]].copy()


class RecordingActor:
    """An actor that keeps a copy of every action it returns (the log of a policy replay)."""

    def __init__(self, actor):
        self.actor, self.actions = actor, []

    def __call__(self, obs, info):
        a = self.actor(obs, info)
        self.actions.append([int(v) for v in a])
        return a


def supervisor_draws(pre: PreStep):
    """(sigma, gain): the supervisor's random draws at a replayed step, from the saved generator state."""
    import numpy as np

    from repro.safety import draw_noise

    rng = np.random.Generator(getattr(np.random, pre.rng_state["bit_generator"])())
    rng.bit_generator.state = pre.rng_state
    st = pre.state
    return draw_noise(rng, st.n_cav, st.n, st.f.shape[1])


def supervisor_report(pre: PreStep, proposed, tn: int):
    """The :class:`~repro.safety.SupervisorReport` of the decision taken at a replayed step: the same
    random draws (:func:`supervisor_draws`), every candidate predicted over the whole horizon."""
    from repro.safety import decide

    sigma, gain = supervisor_draws(pre)
    return decide(pre.state.clone(), proposed, pre.last_executed, tn, sigma, gain, report=True)[1]
