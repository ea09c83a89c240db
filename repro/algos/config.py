"""MA2C's training configuration, torch-free so the CLI can build its options from it cheaply.

Every field's docstring (the string literal under it) is its CLI help (``repro.config.field_docs``).
Bad values raise ``ValueError`` with a one-line message naming the field.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

ALGOS = ("ma2c",)
MODES = ("easy", "medium", "hard")
REWARDS = ("local", "global")
BACKENDS = ("fast", "highway")
STORED_ACTIONS = ("executed", "proposed")
# Fields added after the first cached runs: hashed only when they differ from their default, so the ids
# of runs made before they existed stay valid.
LATER_FIELDS = {"stored_action": "executed"}
MAX_CAV = {"easy": 3, "medium": 4, "hard": 6}  # = repro.sim.scene.MAX_CAV (a test checks)
EVAL_CAV_OFFSET = {"easy": 1, "medium": 2, "hard": 4}  # evaluation episode i runs i + offset CAVs


@dataclass
class TrainConfig:
    algo: str = "ma2c"
    """Learning algorithm: ma2c (the paper's baseline, shared actor-critic with action masking)."""
    mode: str = "hard"
    """Traffic density: easy, medium or hard."""
    seed: int = 0
    """Run seed: env episode k uses SeedSequence([seed, k]); the policy's generators derive from it."""
    reward: str = "local"
    """Training reward: local (regional, the paper's) or global (mean over CAVs)."""
    w_c: float = 200.0
    """Collision penalty weight w_c of the reward."""
    tn: int | None = None
    """Safety-supervisor horizon T_n in policy steps (None = no supervisor)."""
    episodes: int = 20000
    """Number of training episodes (one update each)."""
    init_from: str | None = None
    """Curriculum: run directory of a finished parent run whose final weights initialise this one."""
    backend: str = "fast"
    """Simulator backend: fast (numba) or highway (highway-env reference)."""
    eval_every: int = 200
    """Evaluate (and checkpoint) every this many training episodes."""
    eval_episodes: int = 3
    """Evaluation episodes per evaluation (seeds 0, 20, 40 with i+1/i+2/i+4 CAVs; at most 3)."""
    lr: float = 5e-4
    """RMSprop learning rate."""
    rms_alpha: float = 0.99
    """RMSprop smoothing constant alpha."""
    rms_eps: float = 1e-5
    """RMSprop epsilon."""
    grad_clip: float = 5.0
    """Gradient-norm clip."""
    gamma: float = 0.99
    """Discount factor of the Monte-Carlo returns."""
    reward_scale: float = 20.0
    """Rewards are divided by this before computing returns."""
    entropy_coef: float = 0.01
    """Entropy bonus coefficient (beta_2)."""
    value_coef: float = 1.0
    """Value-loss coefficient (beta_1)."""
    stored_action: str = "executed"
    """Action the update learns from: executed (the safe one, paper Alg. 2) or proposed (the authors' code)."""

    def __post_init__(self):
        for name in ("seed", "episodes", "eval_every", "eval_episodes"):
            setattr(self, name, _as_int(name, getattr(self, name)))
        for name in ("w_c", "lr", "rms_alpha", "rms_eps", "grad_clip", "gamma", "reward_scale",
                     "entropy_coef", "value_coef"):
            setattr(self, name, _as_float(name, getattr(self, name)))
        if self.tn is not None:
            self.tn = _as_int("tn", self.tn)
        if self.init_from is not None:
            self.init_from = str(self.init_from)
        _check(self.algo in ALGOS, f"unknown algo {self.algo!r}; choose one of {', '.join(ALGOS)}")
        _check(self.mode in MODES, f"unknown mode {self.mode!r}; choose one of {', '.join(MODES)}")
        _check(self.reward in REWARDS, f"unknown reward {self.reward!r}; choose 'local' or 'global'")
        _check(self.backend in BACKENDS, f"unknown backend {self.backend!r}; choose 'fast' or 'highway'")
        _check(self.tn is None or self.tn >= 1,
               f"tn (supervisor horizon) must be >= 1 policy step, got {self.tn}")
        _check(self.seed >= 0, f"seed must be >= 0, got {self.seed}")
        _check(self.episodes >= 1, f"episodes must be >= 1, got {self.episodes}")
        _check(self.eval_every >= 1, f"eval_every must be >= 1, got {self.eval_every}")
        n_eval = MAX_CAV[self.mode] - EVAL_CAV_OFFSET[self.mode] + 1
        _check(1 <= self.eval_episodes <= n_eval,
               f"eval_episodes must be in 1..{n_eval} for {self.mode}, got {self.eval_episodes}")
        _check(self.init_from is None or self.init_from.strip() != "", "init_from must be a run directory")
        _check(self.lr > 0, f"lr must be > 0, got {self.lr}")
        _check(0 < self.rms_alpha < 1, f"rms_alpha must be in (0, 1), got {self.rms_alpha}")
        _check(self.rms_eps > 0, f"rms_eps must be > 0, got {self.rms_eps}")
        _check(self.grad_clip > 0, f"grad_clip must be > 0, got {self.grad_clip}")
        _check(0 < self.gamma <= 1, f"gamma must be in (0, 1], got {self.gamma}")
        _check(self.reward_scale > 0, f"reward_scale must be > 0, got {self.reward_scale}")
        _check(self.entropy_coef >= 0, f"entropy_coef must be >= 0, got {self.entropy_coef}")
        _check(self.value_coef >= 0, f"value_coef must be >= 0, got {self.value_coef}")
        _check(self.stored_action in STORED_ACTIONS,
               f"unknown stored_action {self.stored_action!r}; choose 'executed' or 'proposed'")


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


def _as_int(name, value) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral | float | str):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    try:
        out = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if isinstance(value, float) and out != value:
        raise ValueError(f"{name} must be an integer, got {value!r}")
    return out


def _as_float(name, value) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return out
