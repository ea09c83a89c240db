"""K-FAC (Kronecker-factored approximate curvature) for stacks of ``nn.Linear`` layers, ikostrikov-style.

As the authors' MAACKTR uses it (reference-code.md §7.4; Martens & Grosse 2015, Wu et al. 2017):

- per layer, the Fisher block of the weight is approximated by A (x) G with A = E[a a'] over the layer's
  inputs a and G = E[g g'] over the gradients g of a Fisher loss w.r.t. the layer's outputs (per sample:
  the mean loss's output gradient times the batch size); the bias is its own block with A = [1] and the
  layer's G (ikostrikov's split bias);
- A is recorded on every grad-enabled forward at a statistics step (every ``stats_every`` K-FAC steps),
  G during a backward inside :meth:`KFAC.fisher_pass`; both are running means m <- d m + (1 - d) x with
  ``stat_decay`` d, started from the first value;
- every ``eigen_every`` steps the factors are eigendecomposed (``torch.linalg.eigh``) and eigenvalues
  <= 1e-6 set to 0; the natural gradient of a layer is V = Q_g [(Q_g' grad Q_a) / (d_g d_a' + damping +
  weight_decay)] Q_a';
- trust region: every V is scaled by nu = min(1, sqrt(kl_clip / sum(V * grad * lr^2))), then an inner SGD
  (lr * (1 - momentum), momentum) steps with it.

Everything is deterministic: no random numbers here (the caller's Fisher loss draws its own).
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import torch
from torch import nn

EIGEN_FLOOR = 1e-6  # eigenvalues at or below this are treated as 0 (numerical noise of a PSD factor)


class KFAC:
    """K-FAC optimiser of the weights and biases of ``layers`` (each an ``nn.Linear`` with a bias).

    Use: ``logits = net(x)`` (records A), ``with opt.fisher_pass(): fisher_loss.backward(retain_graph=True)``
    (records G) when :attr:`stats_due`, then ``opt.zero_grad(); loss.backward(); opt.step()``.
    """

    def __init__(self, layers, lr: float, momentum: float = 0.9, stat_decay: float = 0.99, kl_clip: float = 0.001,
                 damping: float = 0.01, weight_decay: float = 0.0, stats_every: int = 1, eigen_every: int = 10):
        self.layers = list(layers)
        for layer in self.layers:
            if not isinstance(layer, nn.Linear) or layer.bias is None:
                raise ValueError("KFAC handles nn.Linear layers with a bias only")
        self.params = [p for layer in self.layers for p in (layer.weight, layer.bias)]
        self.lr, self.kl_clip, self.damping, self.weight_decay = lr, kl_clip, damping, weight_decay
        self.stat_decay, self.stats_every, self.eigen_every = stat_decay, stats_every, eigen_every
        self.sgd = torch.optim.SGD(self.params, lr=lr * (1 - momentum), momentum=momentum)
        self.steps = 0
        n = len(self.layers)
        self.m_aa: list[torch.Tensor | None] = [None] * n
        self.m_gg: list[torch.Tensor | None] = [None] * n
        self.d_a: list[torch.Tensor | None] = [None] * n
        self.q_a: list[torch.Tensor | None] = [None] * n
        self.d_g: list[torch.Tensor | None] = [None] * n
        self.q_g: list[torch.Tensor | None] = [None] * n
        self._fisher = False
        for i, layer in enumerate(self.layers):
            layer.register_forward_hook(self._forward_hook(i))

    @property
    def stats_due(self) -> bool:
        """Whether this step records statistics (the caller then runs the Fisher pass)."""
        return self.steps % self.stats_every == 0

    # --- statistics -------------------------------------------------------------------------------------
    def _running(self, current: torch.Tensor | None, new: torch.Tensor) -> torch.Tensor:
        return new.clone() if current is None else self.stat_decay * current + (1 - self.stat_decay) * new

    def _forward_hook(self, i: int):
        def hook(module, inputs, output):
            if not (torch.is_grad_enabled() and self.stats_due):
                return
            a = inputs[0].detach()
            self.m_aa[i] = self._running(self.m_aa[i], a.T @ (a / a.shape[0]))
            if output.requires_grad:
                output.register_hook(lambda grad: self._save_grad(i, grad))

        return hook

    def _save_grad(self, i: int, grad: torch.Tensor) -> None:
        if self._fisher:
            g = grad.detach() * grad.shape[0]  # per-sample gradients of the mean loss
            self.m_gg[i] = self._running(self.m_gg[i], g.T @ (g / g.shape[0]))

    @contextmanager
    def fisher_pass(self):
        """Record G during the backward passes run inside this block."""
        self._fisher = True
        try:
            yield
        finally:
            self._fisher = False

    # --- step -------------------------------------------------------------------------------------------
    def zero_grad(self) -> None:
        self.sgd.zero_grad(set_to_none=True)

    def natural_gradients(self) -> list[torch.Tensor]:
        """The preconditioned ``.grad`` of every parameter (weight, bias per layer), before the KL scaling;
        refreshes the eigendecompositions on an eigen step."""
        if any(m is None for m in self.m_aa + self.m_gg):
            raise RuntimeError("KFAC.step before any statistics (run a forward and a Fisher pass first)")
        if self.steps % self.eigen_every == 0:
            for i in range(len(self.layers)):
                self.d_a[i], self.q_a[i] = _eigh(self.m_aa[i])
                self.d_g[i], self.q_g[i] = _eigh(self.m_gg[i])
        damping = self.damping + self.weight_decay
        out = []
        for i, layer in enumerate(self.layers):
            grad_w, grad_b = layer.weight.grad, layer.bias.grad
            q_g, d_g, q_a, d_a = self.q_g[i], self.d_g[i], self.q_a[i], self.d_a[i]
            v_w = q_g @ ((q_g.T @ grad_w @ q_a) / (d_g[:, None] * d_a[None, :] + damping)) @ q_a.T
            v_b = q_g @ ((q_g.T @ grad_b) / (d_g + damping))  # A = [1]: d_a = 1, Q_a = 1
            out += [v_w, v_b]
        return out

    @torch.no_grad()
    def step(self) -> float:
        """Precondition the gradients, scale them into the trust region, take the SGD step; returns nu."""
        if self.weight_decay > 0:
            for p in self.params:
                p.grad.add_(p, alpha=self.weight_decay)
        naturals = self.natural_gradients()
        vg = float(sum((v * p.grad).sum() for v, p in zip(naturals, self.params, strict=True))) * self.lr ** 2
        nu = min(1.0, math.sqrt(self.kl_clip / vg)) if vg > 0 else 1.0
        for p, v in zip(self.params, naturals, strict=True):
            p.grad = v * nu
        self.sgd.step()
        self.steps += 1
        return nu

    # --- checkpoint -------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"steps": self.steps, "sgd": self.sgd.state_dict(), "m_aa": list(self.m_aa), "m_gg": list(self.m_gg),
                "d_a": list(self.d_a), "q_a": list(self.q_a), "d_g": list(self.d_g), "q_g": list(self.q_g)}

    def load_state_dict(self, state: dict) -> None:
        self.steps = int(state["steps"])
        self.sgd.load_state_dict(state["sgd"])
        for key in ("m_aa", "m_gg", "d_a", "q_a", "d_g", "q_g"):
            setattr(self, key, list(state[key]))


def _eigh(m: torch.Tensor):
    """Eigenvalues (those <= EIGEN_FLOOR set to 0) and eigenvectors of a symmetric factor.

    LAPACK's single-precision solver can fail on a finite, rank-deficient factor (many dead ReLU inputs: zero
    rows and columns): it returned NaN after 12,600 Hard episodes of coded MAACKTR seed 0 (the NaN then
    reached the weights), and raised "failed to converge" after 11,200 Easy episodes of standard MAACKTR
    seed 3.  Only then the factor is decomposed again in double precision: every decomposition that
    succeeded in single precision stays exactly what it was."""
    try:
        d, q = torch.linalg.eigh(m)
        ok = bool(torch.isfinite(d).all() and torch.isfinite(q).all())
    except torch.linalg.LinAlgError:
        ok = False
    if not ok:
        d64, q64 = torch.linalg.eigh(m.double())
        d, q = d64.to(m.dtype), q64.to(m.dtype)
    return d * (d > EIGEN_FLOOR).to(d.dtype), q
