"""The shared episode loop: what is stored and how the metrics are defined (on a scripted fake env)."""

import numpy as np
import torch

from repro.algos.evaluate import EpisodeBuffer, eval_schedule, run_episode


class FakeEnv:
    """Two CAVs; the 'supervisor' replaces agent 0's proposal by (proposal + 1) % 5; 7 steps."""

    def __init__(self, steps=7, crash_at=None):
        self.steps, self.crash_at = steps, crash_at
        self.log = []

    def _info(self):
        return {"action_mask": np.ones((2, 5), bool), "global_reward": 0.5 * self.t,
                "speeds": np.array([20.0, 30.0]) + self.t,
                "crashed": np.array([False, self.t == self.crash_at]),
                "on_main_road": np.array([True, self.t >= 5]), "ramp_cav": np.array([False, True])}

    def reset(self, seed=None, n_cav=None):
        self.t = 0
        self.seed = seed
        return np.full((2, 5, 5), 0.0, np.float32), self._info()

    def step(self, actions):
        proposed = np.asarray(actions).copy()
        executed = proposed.copy()
        executed[0] = (executed[0] + 1) % 5
        self.t += 1
        self.log.append((proposed, executed))
        info = self._info()
        info.update(executed_actions=executed, proposed_actions=proposed, interventions=np.array([True, False]))
        self.supervisor_ms = 2.0 * self.t  # a wall time: the env's attribute, never in info
        obs = np.full((2, 5, 5), float(self.t), np.float32)
        terminated = self.t >= self.steps or self.t == self.crash_at
        return obs, np.array([1.0, 2.0]) * self.t, terminated, False, info


class FirstValid:
    def act(self, obs, mask, u):
        return np.array([int(np.argmax(m)) for m in mask]) + (u[: len(mask)] > 0.5)


def test_buffer_stores_the_executed_action_not_the_proposal():
    env, buf = FakeEnv(), EpisodeBuffer(max_cav=3)
    row = run_episode(env, FirstValid(), torch.Generator().manual_seed(0), seed=11, buffer=buf)
    assert buf.steps == 7 and buf.n_cav == 2 and row["steps"] == 7 and env.seed == 11
    proposed = np.array([p for p, _ in env.log])
    executed = np.array([e for _, e in env.log])
    assert np.any(proposed != executed)
    assert np.array_equal(buf.actions[:7, :2], executed)
    # obs and mask of the state the action was taken in; the reward that followed
    assert np.array_equal(buf.obs[:7, 0, 0, 0], np.arange(7))
    assert np.array_equal(buf.rewards[:7, :2], np.outer(np.arange(1, 8), [1.0, 2.0]))
    assert buf.mask[:7, :2].all()


def test_buffer_can_store_the_proposal_instead():
    env, buf = FakeEnv(), EpisodeBuffer(max_cav=3)
    run_episode(env, FirstValid(), torch.Generator().manual_seed(0), seed=11, buffer=buf, stored_action="proposed")
    proposed = np.array([p for p, _ in env.log])
    assert np.array_equal(buf.actions[:7, :2], proposed)


def test_stored_action_option_keeps_existing_run_ids():
    from repro.algos.config import TrainConfig
    from repro.runs import config_hash, run_id

    base = TrainConfig(mode="medium", seed=0)
    assert base.stored_action == "proposed"  # the default (DECISIONS.md §3, revised)
    assert run_id(base) == "ma2c-medium-local-wc200-s0-2fc43ec6"  # a run cached before the option existed
    # without a supervisor the rule is moot: both values name the same run
    assert run_id(TrainConfig(mode="medium", seed=0, stored_action="executed")) == run_id(base)
    executed = TrainConfig(mode="medium", seed=0, tn=8, stored_action="executed")
    assert run_id(executed) == "ma2c-medium-local-wc200-tn8-s0-b9614887"  # cached before the default flipped
    proposed = TrainConfig(mode="medium", seed=0, tn=8)
    assert "store-proposed" in run_id(proposed) and config_hash(proposed) != config_hash(executed)


def test_episode_metrics():
    row = run_episode(FakeEnv(), FirstValid(), torch.Generator().manual_seed(0), seed=0)
    t = np.arange(1, 8)
    assert row["return"] == 0.5 * t.sum()
    assert row["avg_speed"] == np.mean(25.0 + t)
    assert row["n_cav"] == 2 and row["crashed"] is False and row["merged"] is True
    assert row["interventions"] == 7 and row["supervisor_ms"] == np.mean(2.0 * t)
    crash = run_episode(FakeEnv(crash_at=3), FirstValid(), torch.Generator().manual_seed(0), seed=0)
    assert crash["steps"] == 3 and crash["crashed"] is True and crash["merged"] is False


def test_each_episode_draws_a_fixed_block_of_uniforms():
    g1, g2 = torch.Generator().manual_seed(4), torch.Generator().manual_seed(4)
    run_episode(FakeEnv(steps=3), FirstValid(), g1, seed=0)
    run_episode(FakeEnv(steps=7), FirstValid(), g2, seed=0)
    assert torch.equal(g1.get_state(), g2.get_state())  # episode length does not shift the stream


def test_eval_schedule_is_the_papers():
    assert eval_schedule("easy") == [(0, 1), (20, 2), (40, 3)]
    assert eval_schedule("medium") == [(0, 2), (20, 3), (40, 4)]
    assert eval_schedule("hard") == [(0, 4), (20, 5), (40, 6)]
