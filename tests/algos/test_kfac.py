"""K-FAC on tiny problems: the Kronecker factors, the natural gradient (= damped inverse of A (x) G applied
to the gradient), the trust-region scaling, the eigen refresh schedule, weight decay and the checkpoint."""

import math
from pathlib import Path

import pytest
import torch
from torch import nn

from repro.algos.kfac import KFAC
from repro.algos.nets import linear


def layer_(n_in=3, n_out=2, seed=0):
    return linear(n_in, n_out, torch.Generator().manual_seed(seed))


def batch(seed=1, b=6, n_in=3):
    return torch.randn(b, n_in, generator=torch.Generator().manual_seed(seed))


def fisher_and_loss(opt, layer, x, target):
    """A forward (records A), a Fisher pass on 0.5 ||y||^2 (records G), then the loss gradient."""
    y = layer(x)
    with opt.fisher_pass():
        (0.5 * y.pow(2).sum(dim=1)).mean().backward(retain_graph=True)
    opt.zero_grad()
    (y - target).pow(2).mean().backward()
    return y


def test_factors_are_the_input_and_per_sample_output_gradient_covariances():
    layer, x = layer_(), batch()
    opt = KFAC([layer], lr=0.1)
    y = fisher_and_loss(opt, layer, x, torch.zeros(6, 2))
    b = x.shape[0]
    assert torch.allclose(opt.m_aa[0], x.T @ x / b)
    g = y.detach()  # d(0.5 ||y_i||^2)/dy_i per sample
    assert torch.allclose(opt.m_gg[0], g.T @ g / b, atol=1e-6)


def test_running_average_of_the_factors():
    layer, x1, x2 = layer_(), batch(1), batch(2)
    opt = KFAC([layer], lr=0.1, stat_decay=0.9, eigen_every=10)
    fisher_and_loss(opt, layer, x1, torch.zeros(6, 2))
    opt.step()
    fisher_and_loss(opt, layer, x2, torch.zeros(6, 2))
    expected = 0.9 * (x1.T @ x1 / 6) + 0.1 * (x2.T @ x2 / 6)
    assert torch.allclose(opt.m_aa[0], expected, atol=1e-6)


def test_no_statistics_outside_a_statistics_step_or_without_grad():
    layer, x = layer_(), batch()
    opt = KFAC([layer], lr=0.1, stats_every=2)
    with torch.no_grad():
        layer(x)
    assert opt.m_aa[0] is None
    fisher_and_loss(opt, layer, x, torch.zeros(6, 2))
    opt.step()  # step 1: not a statistics step
    m = opt.m_aa[0].clone()
    assert not opt.stats_due
    layer(batch(3))
    assert torch.equal(opt.m_aa[0], m)


def test_natural_gradient_inverts_the_damped_kronecker_factored_fisher():
    layer, x = layer_(4, 3), batch(b=20, n_in=4)
    damping = 0.05
    opt = KFAC([layer], lr=0.1, damping=damping)
    fisher_and_loss(opt, layer, x, torch.ones(20, 3))
    v_w, v_b = opt.natural_gradients()
    a, g = opt.m_aa[0].double(), opt.m_gg[0].double()
    # (A (x) G + damping I) vec(V) = vec(grad)  <=>  G V A + damping V = grad (full-rank factors)
    assert torch.allclose(g @ v_w.double() @ a + damping * v_w.double(), layer.weight.grad.double(), atol=1e-5)
    # bias: A = [1]
    assert torch.allclose(g @ v_b.double() + damping * v_b.double(), layer.bias.grad.double(), atol=1e-5)


def test_step_is_the_trust_region_scaled_natural_gradient_through_momentum_sgd():
    layer, x = layer_(), batch()
    lr, kl_clip, momentum = 0.5, 1e-4, 0.9
    opt = KFAC([layer], lr=lr, kl_clip=kl_clip, momentum=momentum)
    fisher_and_loss(opt, layer, x, torch.ones(6, 2))
    before = [p.detach().clone() for p in (layer.weight, layer.bias)]
    grads = [p.grad.clone() for p in (layer.weight, layer.bias)]
    naturals = opt.natural_gradients()
    vg = sum(float((v * g).sum()) for v, g in zip(naturals, grads, strict=True)) * lr**2
    nu = opt.step()
    assert vg > kl_clip and nu == pytest.approx(math.sqrt(kl_clip / vg))  # the trust region binds here
    for p, p0, v in zip((layer.weight, layer.bias), before, naturals, strict=True):
        # first SGD step: momentum buffer = gradient, update = -lr (1 - momentum) nu v
        assert torch.allclose(p.detach(), p0 - lr * (1 - momentum) * nu * v, atol=1e-7)
    assert opt.steps == 1


def test_small_steps_are_not_scaled():
    layer, x = layer_(), batch()
    opt = KFAC([layer], lr=1e-4, kl_clip=1.0)
    fisher_and_loss(opt, layer, x, torch.ones(6, 2))
    assert opt.step() == 1.0


def test_eigendecomposition_only_every_eigen_every_steps():
    layer = layer_()
    opt = KFAC([layer], lr=0.01, eigen_every=3)
    qs = []
    for k in range(4):
        fisher_and_loss(opt, layer, batch(10 + k), torch.ones(6, 2))
        opt.step()
        qs.append(opt.q_a[0].clone())
    assert torch.equal(qs[0], qs[1]) and torch.equal(qs[1], qs[2])  # steps 0, 1, 2: decomposed at 0
    assert not torch.equal(qs[2], qs[3])  # step 3: refreshed


def test_rank_deficient_factors_stay_finite():
    layer = layer_(3, 2)
    opt = KFAC([layer], lr=0.1)
    fisher_and_loss(opt, layer, batch(b=1), torch.ones(1, 2))  # A and G of rank 1
    opt.step()
    assert (opt.d_a[0] == 0).sum() == 2 and all(torch.isfinite(p).all() for p in layer.parameters())


def test_weight_decay_is_added_to_the_gradient():
    layer_a, layer_b = layer_(), layer_()
    x = batch()
    plain, decayed = KFAC([layer_a], lr=0.1), KFAC([layer_b], lr=0.1, weight_decay=0.1)
    fisher_and_loss(plain, layer_a, x, torch.ones(6, 2))
    fisher_and_loss(decayed, layer_b, x, torch.ones(6, 2))
    for p in layer_a.parameters():  # what the decayed optimiser does, by hand
        p.grad.add_(p.detach(), alpha=0.1)
    plain.damping = 0.01 + 0.1  # and its damping: damping + weight_decay
    plain.step()
    decayed.step()
    assert torch.allclose(layer_a.weight, layer_b.weight) and torch.allclose(layer_a.bias, layer_b.bias)


def test_state_dict_round_trip_continues_identically():
    def run(resume_at=None):
        layer = layer_(seed=3)
        opt = KFAC([layer], lr=0.1, eigen_every=2)
        for k in range(5):
            if k == resume_at:
                state = {"model": {n: t.clone() for n, t in layer.state_dict().items()}, "opt": opt.state_dict()}
                layer = layer_(seed=4)
                opt = KFAC([layer], lr=0.1, eigen_every=2)
                layer.load_state_dict(state["model"])
                opt.load_state_dict(state["opt"])
            fisher_and_loss(opt, layer, batch(20 + k), torch.ones(6, 2))
            opt.step()
        return layer.state_dict()

    a, b = run(), run(resume_at=3)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_only_linear_layers_with_bias():
    with pytest.raises(ValueError, match="nn.Linear"):
        KFAC([nn.Linear(2, 2, bias=False)], lr=0.1)
    with pytest.raises(RuntimeError, match="before any statistics"):
        layer = layer_()
        opt = KFAC([layer], lr=0.1)
        layer(batch()).sum().backward()
        opt.step()


@pytest.mark.parametrize("failure", ["nan", "raises"])
def test_a_failed_single_precision_decomposition_is_redone_in_double(monkeypatch, failure):
    # LAPACK's float32 eigh returned NaN on a finite rank-deficient factor in a Hard MAACKTR run, and raised
    # "failed to converge" in an Easy one; the fallback must give the double-precision decomposition, and
    # leave successful float32 results untouched.
    from repro.algos import kfac

    m = torch.diag(torch.tensor([2.0, 0.0, 1.0]))
    finite = kfac._eigh(m)
    real_eigh = torch.linalg.eigh

    def fails_in_single(t):
        if t.dtype == torch.float32 and failure == "raises":
            raise torch.linalg.LinAlgError("linalg.eigh: The algorithm failed to converge")
        d, q = real_eigh(t)
        return (torch.full_like(d, math.nan), q) if t.dtype == torch.float32 else (d, q)

    monkeypatch.setattr(torch.linalg, "eigh", fails_in_single)
    d, q = kfac._eigh(m)
    assert d.dtype == q.dtype == torch.float32
    d64, q64 = real_eigh(m.double())
    assert torch.equal(d, (d64 * (d64 > kfac.EIGEN_FLOOR)).float()) and torch.equal(q, q64.float())
    assert torch.equal(d, finite[0]) and torch.equal(q, finite[1])  # (this factor: the same either way)


def test_the_factor_that_stopped_a_standard_maacktr_run_decomposes():
    # The 128 x 128 input factor A of standard MAACKTR Easy seed 3 after 11,200 episodes (one dead input: a
    # zero row and column), on which float32 eigh raised on the AMD EPYC machine that trained it.
    from repro.algos import kfac

    m = torch.load(Path(__file__).parent / "data" / "kfac_factor_eigh_fails_float32.pt")
    d, q = kfac._eigh(m)
    assert d.dtype == q.dtype == torch.float32 and torch.isfinite(d).all() and torch.isfinite(q).all()
    assert (d >= 0).all() and (d == 0).sum() >= 1  # PSD, the dead input's direction floored to 0
    assert torch.allclose(q @ torch.diag(d) @ q.T, m, atol=1e-5)
