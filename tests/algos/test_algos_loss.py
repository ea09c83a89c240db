"""The A2C loss pieces on tiny hand-made batches (exact numbers)."""

import math

import numpy as np
import pytest
import torch

from repro.algos.config import TrainConfig
from repro.algos.evaluate import EpisodeBuffer
from repro.algos.losses import a2c_loss
from repro.algos.nets import MASKED_LOGIT
from repro.algos.returns import episode_batch


def test_a2c_loss_pieces():
    M = MASKED_LOGIT
    logits = torch.tensor([[0.0, 0.0, M, M, M], [math.log(3.0), 0.0, M, M, M]], requires_grad=True)
    values = torch.tensor([1.0, -0.5], requires_grad=True)
    actions = torch.tensor([0, 1])
    returns = torch.tensor([2.0, 2.0])
    loss, pieces = a2c_loss(logits, values, actions, returns, entropy_coef=0.01, value_coef=1.0)

    assert torch.allclose(pieces["advantage"], torch.tensor([1.0, 2.5]))
    # -mean(log pi(a|s) * A) = -(log(1/2) * 1 + log(1/4) * 2.5) / 2 = 3 log 2
    assert math.isclose(float(pieces["policy"]), 3 * math.log(2), rel_tol=1e-6)
    h2 = -(0.75 * math.log(0.75) + 0.25 * math.log(0.25))
    assert math.isclose(float(pieces["entropy"]), (math.log(2) + h2) / 2, rel_tol=1e-6)
    assert math.isclose(float(pieces["value"]), (1.0 + 6.25) / 2, rel_tol=1e-6)
    expected = 3 * math.log(2) - 0.01 * (math.log(2) + h2) / 2 + 1.0 * 3.625
    assert math.isclose(float(loss.detach()), expected, rel_tol=1e-6)

    loss.backward()
    # the advantage is detached: V only gets the value-loss gradient 2 (V - G) / N
    assert torch.allclose(values.grad, torch.tensor([-1.0, -2.5]))
    # masked logits get no gradient at all
    assert torch.all(logits.grad[:, 2:] == 0)
    assert torch.isfinite(logits.grad).all()


@pytest.mark.parametrize("coefs", [(0.0, 0.0), (0.5, 2.0)])
def test_coefficients_weight_the_pieces(coefs):
    ent, val = coefs
    logits = torch.tensor([[0.3, -0.2, 0.1, 0.0, 1.0]])
    values, actions, returns = torch.tensor([0.5]), torch.tensor([4]), torch.tensor([-1.0])
    loss, p = a2c_loss(logits, values, actions, returns, ent, val)
    assert math.isclose(float(loss), float(p["policy"] - ent * p["entropy"] + val * p["value"]), rel_tol=1e-6)


def test_episode_batch_scales_rewards_and_keeps_executed_actions():
    buf = EpisodeBuffer(max_cav=3)
    buf.steps, buf.n_cav = 2, 2
    buf.obs[:2, :2] = np.arange(2 * 2 * 25, dtype=np.float32).reshape(2, 2, 5, 5)
    buf.rewards[:2, :2] = [[20.0, 40.0], [20.0, -20.0]]
    buf.actions[:2, :2] = [[3, 1], [0, 4]]
    buf.mask[:2, :2] = True
    buf.mask[1, 1, 4] = False  # an executed action outside the mask is unmasked for the update
    cfg = TrainConfig(gamma=0.5)
    obs, mask, actions, returns = episode_batch(buf, cfg)
    # flattening is time-major: (t0 a0, t0 a1, t1 a0, t1 a1)
    assert torch.equal(actions, torch.tensor([3, 1, 0, 4]))
    assert torch.allclose(returns, torch.tensor([1 + 0.5, 2 - 0.5, 1.0, -1.0]))
    assert torch.equal(obs, torch.from_numpy(buf.obs[:2, :2].reshape(4, 5, 5)))
    assert bool(mask[3, 4]) and mask.all()
