"""Regression guard: the standard MAPPO and MAACKTR learn (the coded variants are degenerate by construction,
DECISIONS.md §5).  A quick check per algorithm that one update moves the policy toward the rewarded action,
and (slow) short Easy runs of the paper's three seeds: MAPPO's training return rises and its entropy falls in
each within 1,000 episodes, and its test-protocol return rises on average; MAACKTR (K-FAC's small trust region:
about MAA2C's pace) leaves the uniform policy and its return and speed rise within 2,000."""

import numpy as np
import pytest
import torch
from algo_test_helpers import hand_buffer

from repro import runs
from repro.algos import evaluate, maacktr, mappo
from repro.algos.config import MAACKTRConfig, MAPPOConfig
from repro.algos.evaluate import STREAM_TEST, TEST_SEEDS, evaluate_policy, policy_generator
from repro.envs import make_env

FASTER = 3


def rewarded_buffer(seed: int, steps: int = 20, n_cav: int = 3):
    """Random observations and uniformly random actions; the reward is 20 (1 after scaling) on FASTER."""
    buf = hand_buffer(n_cav, steps, seed)
    buf.rewards[:steps, :n_cav] = 20.0 * (buf.actions[:steps, :n_cav] == FASTER)
    buf.scenes = np.random.default_rng(seed + 7).normal(size=(buf.obs.shape[0], 6, 6)).astype(np.float32)
    return buf


def p_faster(policy, buf) -> float:
    obs = buf.obs[:buf.steps, :buf.n_cav].reshape(-1, 5, 5)
    logits = policy.logits(obs)
    p = np.exp(logits - logits.max(1, keepdims=True))
    return float((p[:, FASTER] / p.sum(1)).mean())


def test_standard_mappo_update_favours_the_rewarded_action():
    learner = mappo.StandardMAPPO(MAPPOConfig(mode="easy", batch_episodes=2))
    bufs = [rewarded_buffer(0), rewarded_buffer(1)]
    before = p_faster(learner.policy, bufs[0])
    for b in bufs:
        learner.update(b)
    assert learner.updates == 1 and p_faster(learner.policy, bufs[0]) > before + 0.05


def test_standard_maacktr_favours_the_rewarded_action_and_coded_barely_moves():
    """K-FAC's trust region (kl_clip 0.001) lets the policy move only once the critic has learnt the values
    (about 25 steps here); at the coded step size (lr 5e-4: the degenerate case the standard variant fixes)
    the policy stays where it started."""
    buf = rewarded_buffer(0, steps=40)
    moved = {}
    for variant in ("standard", "coded"):
        learner = maacktr.LEARNERS[variant](MAACKTRConfig(mode="easy", variant=variant))
        before = p_faster(learner.policy, buf)
        for _ in range(48):
            learner.update(buf)
        moved[variant] = p_faster(learner.policy, buf) - before
    # measured: standard 0.225 -> 0.421, coded 0.225 -> 0.227
    assert moved["standard"] > 0.15 and abs(moved["coded"]) < 0.01


def _test_return(env, policy, seed: int) -> float:
    rows = evaluate_policy(env, policy, policy_generator(seed, STREAM_TEST), [(s, None) for s in TEST_SEEDS])
    return float(np.mean([r["return"] for r in rows]))


def _quarters(run, episodes: int):
    import pandas as pd

    tr = pd.read_csv(run / runs.TRAIN_CSV)
    return tr[tr.episode < episodes // 4], tr[tr.episode >= episodes - episodes // 4]


# One short run is one trajectory: which way it goes in its first thousand episodes depends on the last bits
# of float32 arithmetic, which differ between CPU types (one seed's test return rose +54 on one machine and +6
# on another).  So the guards hold over the paper's three seeds, with margins below the smallest rise measured.
GUARD_SEEDS = (0, 2000, 2021)


@pytest.mark.slow
def test_standard_mappo_learns_on_easy(tmp_path):
    rises = []
    for seed in GUARD_SEEDS:
        cfg = MAPPOConfig(mode="easy", episodes=1000, eval_every=500, seed=seed)
        env = make_env(cfg.task)
        start = _test_return(env, mappo.StandardMAPPO(cfg).policy, seed)
        run = mappo.train(cfg, tmp_path / runs.run_id(cfg), progress=False)
        end = _test_return(env, mappo.load_policy(run / runs.MODEL), seed)
        assert evaluate.test_run(run, progress=False)["return"]["mean"] == pytest.approx(end)
        first, last = _quarters(run, cfg.episodes)
        # measured (AMD EPYC): training return +29.6 / +14.3 / +19.6, entropy 1.56 -> 1.40-1.46
        assert last["return"].mean() > first["return"].mean() + 8, f"seed {seed}"
        assert last.entropy.mean() < first.entropy.mean() - 0.03, f"seed {seed}"
        rises.append(end - start)
    # measured: test-protocol return +5.9 / +20.9 / +51.1 (mean +26.0)
    assert np.mean(rises) > 12, rises


@pytest.mark.slow
def test_standard_maacktr_learns_on_easy(tmp_path):
    speed_rises = []
    for seed in GUARD_SEEDS:
        cfg = MAACKTRConfig(mode="easy", episodes=2000, eval_every=500, seed=seed)
        run = maacktr.train(cfg, tmp_path / runs.run_id(cfg), progress=False)
        first, last = _quarters(run, cfg.episodes)
        # measured (AMD EPYC): training return +7.1 / +9.3 / +14.0, last-quarter entropy 1.568 / 1.529 / 1.565
        # (uniform: 1.609), speed +3.1 / +1.7 / +0.4 m/s (seed 2021 learnt to crash less instead: 0.41 -> 0.32)
        assert last["return"].mean() > first["return"].mean() + 4, f"seed {seed}"
        assert last.entropy.mean() < 1.59 and torch.load(run / runs.MODEL, weights_only=True)
        speed_rises.append(last.avg_speed.mean() - first.avg_speed.mean())
    assert np.mean(speed_rises) > 1.0, speed_rises
