"""Training configurations, torch-free so the CLI and the figures can use them cheaply.

- :class:`TrainConfig`: MA2C, the paper's baseline (DECISIONS.md §3);
- :class:`MAA2CConfig`, :class:`MAPPOConfig`, :class:`MAACKTRConfig`: the paper's MARL benchmarks (§5):
  global reward by default, no action masking, no safety supervisor (``tn`` must stay None).

:data:`CONFIGS` maps an ``algo`` to its class.  Every field's docstring (the string literal under it) is
its CLI help (``repro.config.field_docs``).  Bad values raise ``ValueError`` with a one-line message
naming the field.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

from repro import algorithms
from repro.protocol import EVAL_CAV_OFFSET_BY_LANES  # noqa: F401 - read here by its older users
from repro.runs import LATER_FIELDS
from repro.scenario import MAX_CAV_BY_LANES, POLICY_STEPS
from repro.task import Task, task_of
from repro.task import as_float as _as_float
from repro.task import as_int as _as_int
from repro.task import check as _check

STORED_ACTIONS = ("executed", "proposed")
VARIANTS = ("standard", "coded")  # of MAPPO and MAACKTR (DECISIONS.md §5, revised)
# The fields only standard MAPPO has (Yu et al. 2022), with their defaults; None in a coded config.
MAPPO_STANDARD_ONLY = {"gae_lambda": 0.95, "epochs": 15, "batch_episodes": 10, "value_clip": 0.2,
                       "entropy_coef": 0.01, "value_coef": 1.0, "adam_eps": 1e-5, "huber_delta": 10.0}


@dataclass
class RunConfig:
    """The fields every algorithm's config has: the RunSpec key fields and the curriculum parent."""

    ALGO: ClassVar[str] = ""  # the ``algo`` this class configures (its row of the table, repro.algorithms)

    algo: str = ""
    """Learning algorithm."""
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
    """Curriculum: run directory of a finished parent run (same algorithm) whose final weights initialise this one."""
    backend: str = "fast"
    """Simulator backend: fast (numba) or highway (highway-env reference)."""
    eval_every: int = 200
    """Evaluate (and checkpoint) every this many training episodes."""
    eval_episodes: int = 3
    """Evaluation episodes per evaluation (seeds 0, 20, 40 with i+1/i+2/i+4 CAVs; at most 3)."""

    def unused_fields(self) -> frozenset[str]:
        """Fields that do not apply to this config (None, neither checked nor hashed): see VariantConfig."""
        return frozenset()

    def __post_init__(self):
        _check_run_fields(self)

    @property
    def task(self) -> Task:
        """What the run trains and tests on (mode, lanes, reward weights, backend, supervisor): its fields of
        :class:`repro.task.Task`, the rest the task's defaults."""
        return task_of(self)


@dataclass
class RMSpropConfig(RunConfig):
    """RunConfig + the RMSprop optimiser (MA2C, MAA2C; coded MAPPO's actor and critic)."""

    lr: float = 5e-4
    """RMSprop learning rate."""
    rms_alpha: float = 0.99
    """RMSprop smoothing constant alpha."""
    rms_eps: float = 1e-5
    """RMSprop epsilon."""

    def __post_init__(self):
        super().__post_init__()
        _coerce_floats(self, "lr", "rms_alpha", "rms_eps")
        _check_positive(self, "lr", "rms_eps")
        _check_open_unit(self, "rms_alpha")


@dataclass
class A2CConfig(RunConfig):
    """RunConfig + the A2C update every learning algorithm builds on: Monte-Carlo returns of the scaled
    rewards, the entropy bonus and value-loss weights, the gradient-norm clip (MAPPO: its GAE returns)."""

    grad_clip: float = 5.0
    """Gradient-norm clip."""
    gamma: float = 0.99
    """Discount factor of the returns."""
    reward_scale: float = 20.0
    """Rewards are divided by this before computing returns."""
    entropy_coef: float = 0.01
    """Entropy bonus coefficient (beta_2)."""
    value_coef: float = 1.0
    """Value-loss coefficient (beta_1)."""

    def __post_init__(self):
        super().__post_init__()
        _coerce_floats(self, "grad_clip", "gamma", "reward_scale", "entropy_coef", "value_coef")
        _check_positive(self, "grad_clip")
        _check_returns(self)
        _check_nonnegative(self, "entropy_coef", "value_coef")


@dataclass
class TrainConfig(A2CConfig, RMSpropConfig):
    """MA2C, the paper's baseline: the A2C update with RMSprop."""

    ALGO: ClassVar[str] = algorithms.configured_by("TrainConfig")

    algo: str = ALGO
    """Learning algorithm: ma2c (the paper's baseline, shared actor-critic with action masking)."""
    stored_action: str = "proposed"
    """Action the update learns from when the supervisor is on: proposed (the policy's sample; the supervisor is
    part of the transition, DECISIONS.md §3) or executed (the safe a', the paper's Alg. 2 as written)."""
    lanes: int = 1
    """Through lanes: 1 (the paper's main scenario) or 2 (the multiple through-lane case, paper §V-G: N = 8
    observed vehicles, more traffic, lane-change cost)."""
    w_l: float | None = None
    """Lane-change cost weight w_l of the reward (r_l = -1 per executed valid lane change); None = the
    scenario's: 0 with 1 through lane, 2 with 2."""
    supervisor_mode: str = "paper"
    """Safety-supervisor variant (with --tn): paper or legacy. paper: the paper's Algorithm 1 predicted with the
    simulator (DECISIONS.md §4); legacy: the authors' code with its quirks (reference-code.md §6)."""

    def __post_init__(self):
        super().__post_init__()
        _check(self.stored_action in STORED_ACTIONS,
               f"unknown stored_action {self.stored_action!r}; choose 'executed' or 'proposed'")


# --- the paper's MARL benchmarks (DECISIONS.md §5; reference-code.md §7.3-7.4): global reward by default,
# no supervisor (tn must stay None), no masking ------------------------------------------------------------
@dataclass
class BenchmarkConfig(RunConfig):
    """A MARL benchmark's run: the global reward by default, no safety supervisor.  A benchmark's config lists
    it first among its bases, so these defaults override RunConfig's."""

    reward: str = "global"
    """Training reward: global (mean over CAVs, the paper's benchmark setting) or local (regional)."""
    tn: int | None = None
    """Safety-supervisor horizon: must stay None (the benchmarks run without the supervisor)."""


@dataclass
class MAA2CConfig(BenchmarkConfig, A2CConfig, RMSpropConfig):
    """MAA2C: MA2C's A2C update with RMSprop on a plain network, unmasked."""

    ALGO: ClassVar[str] = algorithms.configured_by("MAA2CConfig")

    algo: str = ALGO
    """Learning algorithm: maa2c (benchmark: MA2C's A2C on a plain 25-128-128 shared trunk, no masking)."""


@dataclass
class VariantConfig(BenchmarkConfig):
    """A benchmark with two implementations (DECISIONS.md §5, revised): ``standard`` (the published algorithm,
    the default) and ``coded`` (the authors' public code, bit-identical to the runs cached before the variants
    existed).  A field whose default depends on the variant defaults to None, resolved from
    :attr:`VARIANT_DEFAULTS` before the other fields are checked; a field only the other variant uses must stay
    None (it is not hashed, nor checked: :meth:`unused_fields`)."""

    VARIANT_DEFAULTS: ClassVar[dict] = {"standard": {}, "coded": {}}

    variant: str = "standard"
    """Implementation: standard (the published algorithm, the default) or coded (the authors' public code)."""

    def unused_fields(self) -> frozenset[str]:
        own = self.VARIANT_DEFAULTS.get(self.variant, {})
        return frozenset(set().union(*self.VARIANT_DEFAULTS.values()) - set(own))

    def __post_init__(self):
        _check(self.variant in VARIANTS, f"unknown variant {self.variant!r}; choose 'standard' or 'coded'")
        for name in sorted(self.unused_fields()):
            _check(getattr(self, name) is None,
                   f"{name} does not apply to the {self.variant} variant of {self.algo} (got {getattr(self, name)!r})")
        for name, default in self.VARIANT_DEFAULTS[self.variant].items():
            if getattr(self, name) is None:
                setattr(self, name, default)
        super().__post_init__()


@dataclass
class MAPPOConfig(VariantConfig, A2CConfig, RMSpropConfig):
    """MAPPO: lr is the actor's learning rate (standard: Adam; coded: RMSprop); an episode is one update of the
    coded variant (one step per agent), one of batch_episodes of the standard variant's updates."""

    ALGO: ClassVar[str] = algorithms.configured_by("MAPPOConfig")
    VARIANT_DEFAULTS: ClassVar[dict] = {
        "standard": {"grad_clip": 10.0, **MAPPO_STANDARD_ONLY},
        "coded": {"grad_clip": 5.0, "rms_alpha": 0.99, "rms_eps": 1e-8, "target_update_every": 3},
    }

    algo: str = ALGO
    """Learning algorithm: mappo (benchmark: PPO actor shared by the CAVs; standard: centralised V, GAE, several
    epochs per batch; coded: Q(s,a) critic, old policy refreshed every 3 episodes)."""
    variant: str = "standard"
    """Implementation: standard (Yu et al. 2022: V on an agent-specific global state, GAE, clipped value, entropy,
    Adam, several epochs per batch of episodes; the default) or coded (the authors' code, reference-code.md §7.3)."""
    rms_alpha: float | None = None
    """Coded only: RMSprop smoothing constant alpha, actor and critic (None = 0.99)."""
    rms_eps: float | None = None
    """Coded only: RMSprop epsilon (None = 1e-8, torch's default: the authors' MAPPO does not pass the ini's 1e-5)."""
    grad_clip: float | None = None
    """Gradient-norm clip, actor and critic (None = the variant's: standard 10, coded 5)."""
    entropy_coef: float | None = None
    """Standard only: entropy bonus coefficient (None = 0.01)."""
    value_coef: float | None = None
    """Standard only: value-loss coefficient (None = 1)."""
    critic_lr: float = 5e-4
    """Learning rate of the critic (standard: V, Adam; coded: Q(s,a), RMSprop)."""
    clip_eps: float = 0.2
    """PPO clip range epsilon: the ratio is clipped to [1 - eps, 1 + eps]."""
    target_update_every: int | None = None
    """Coded only: the old policy and the target critic are hard-copied every this many episodes (None = 3)."""
    gae_lambda: float | None = None
    """Standard only: GAE lambda (None = 0.95)."""
    epochs: int | None = None
    """Standard only: PPO epochs (full-batch actor and critic steps) per batch (None = 15)."""
    batch_episodes: int | None = None
    """Standard only: training episodes per on-policy batch, i.e. per update (None = 10)."""
    value_clip: float | None = None
    """Standard only: the new V is clipped to the old V +- this in the clipped value loss (None = 0.2)."""
    adam_eps: float | None = None
    """Standard only: Adam epsilon, actor and critic (None = 1e-5)."""
    huber_delta: float | None = None
    """Standard only: delta of the Huber value loss on normalised returns (None = 10)."""

    def __post_init__(self):
        super().__post_init__()
        _coerce_floats(self, "critic_lr", "clip_eps", "gae_lambda", "value_clip", "adam_eps", "huber_delta")
        _check_positive(self, "critic_lr", "value_clip", "adam_eps", "huber_delta")
        _check_open_unit(self, "clip_eps")
        for name in ("target_update_every", "epochs", "batch_episodes"):
            if name not in self.unused_fields():
                setattr(self, name, _as_int(name, getattr(self, name)))
                _check(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        if self.variant == "standard":
            _check(0 <= self.gae_lambda <= 1, f"gae_lambda must be in [0, 1], got {self.gae_lambda}")


@dataclass
class MAACKTRConfig(VariantConfig, A2CConfig):
    """MAACKTR: the A2C update with K-FAC (value_coef 1 as the authors' code, whose vf_coef 0.5 is unused); an
    episode is one K-FAC step of the standard variant, one per agent of the coded variant."""

    ALGO: ClassVar[str] = algorithms.configured_by("MAACKTRConfig")
    VARIANT_DEFAULTS: ClassVar[dict] = {"standard": {"lr": 0.25}, "coded": {"lr": 5e-4}}

    algo: str = ALGO
    """Learning algorithm: maacktr (benchmark: A2C on a plain 25-128-128 shared trunk, K-FAC natural gradient)."""
    variant: str = "standard"
    """Implementation: standard (K-FAC at its published step size lr 0.25, one step per episode on all agents'
    transitions; the default) or coded (the authors' code: lr 5e-4, one step per agent, reference-code.md §7.4)."""
    lr: float | None = None
    """K-FAC learning rate (the inner SGD steps with lr * (1 - momentum); None = the variant's: standard 0.25,
    coded 5e-4)."""
    momentum: float = 0.9
    """Momentum of K-FAC's inner SGD."""
    stat_decay: float = 0.99
    """Decay of K-FAC's running Kronecker factors."""
    kl_clip: float = 0.001
    """K-FAC trust region: the step is scaled so that lr^2 * g'F^-1 g <= kl_clip."""
    damping: float = 0.01
    """Tikhonov damping added to the Kronecker-factored Fisher's eigenvalues."""
    weight_decay: float = 0.0
    """L2 weight decay added to the gradient before preconditioning."""
    stats_every: int = 1
    """K-FAC statistics (and the Fisher pass) every this many K-FAC steps (T_s)."""
    eigen_every: int = 10
    """Eigendecomposition of the Kronecker factors every this many K-FAC steps (T_f)."""
    vf_fisher_coef: float = 1.0
    """Weight of the value term in the Fisher pass (sampled-value loss with N(0,1) noise)."""

    def __post_init__(self):
        super().__post_init__()
        for name in ("stats_every", "eigen_every"):
            setattr(self, name, _as_int(name, getattr(self, name)))
        _coerce_floats(self, "lr", "momentum", "stat_decay", "kl_clip", "damping", "weight_decay", "vf_fisher_coef")
        _check_positive(self, "lr")
        _check(0 <= self.momentum < 1, f"momentum must be in [0, 1), got {self.momentum}")
        _check_open_unit(self, "stat_decay")
        _check_positive(self, "kl_clip", "damping")
        _check_nonnegative(self, "weight_decay", "vf_fisher_coef")
        _check(self.stats_every >= 1, f"stats_every must be >= 1, got {self.stats_every}")
        _check(self.eigen_every >= 1, f"eigen_every must be >= 1, got {self.eigen_every}")


# --- an independent library's MAPPO (issue 30; repro.interop, docs/interop.md): BenchMARL's own defaults ---
@dataclass
class BenchMARLMAPPOConfig(BenchmarkConfig):
    """MAPPO as BenchMARL 1.5.2 trains it (TorchRL 0.11.1), with BenchMARL's own default hyperparameters (its
    ``conf/experiment/base_experiment.yaml``, ``conf/algorithm/mappo.yaml``, ``conf/model/layers/mlp.yaml``), not
    ours: the cross-check of our MAPPO (supplement tableS5 / figS5).  The budget is counted the library's way, in
    frames (one frame = one joint step of one env): ``episodes`` x 100 policy steps (20,000 episodes: 2,000,000
    frames, the most steps our 20,000-episode runs can take; :meth:`max_frames`); ``eval_every`` counts training
    episodes, as ours."""

    ALGO: ClassVar[str] = algorithms.configured_by("BenchMARLMAPPOConfig")

    algo: str = ALGO
    """Learning algorithm: benchmarl-mappo (BenchMARL's MAPPO on the merge task, repro.interop; needs the interop
    extra)."""
    lanes: int = 1
    """Through lanes: 1 (the paper's main scenario) or 2 (paper §V-G)."""
    lr: float = 5e-5
    """BenchMARL: Adam learning rate, actor and critic (experiment.lr)."""
    adam_eps: float = 1e-6
    """BenchMARL: Adam epsilon (experiment.adam_eps)."""
    gamma: float = 0.99
    """BenchMARL: discount factor (experiment.gamma)."""
    clip_grad_val: float = 5.0
    """BenchMARL: gradient-norm clip (experiment.clip_grad_norm true, clip_grad_val)."""
    frames_per_batch: int = 6000
    """BenchMARL: frames collected per iteration (experiment.on_policy_collected_frames_per_batch)."""
    n_envs: int = 10
    """BenchMARL: envs stepped in series by the collector (experiment.on_policy_n_envs_per_worker)."""
    minibatch_iters: int = 45
    """BenchMARL: passes over the batch per iteration (experiment.on_policy_n_minibatch_iters)."""
    minibatch_size: int = 400
    """BenchMARL: frames per minibatch (experiment.on_policy_minibatch_size)."""
    clip_epsilon: float = 0.2
    """BenchMARL: PPO clip range (algorithm.clip_epsilon)."""
    entropy_coef: float = 0.0
    """BenchMARL: entropy bonus coefficient (algorithm.entropy_coef)."""
    critic_coef: float = 1.0
    """BenchMARL: value-loss coefficient, L2 loss (algorithm.critic_coef, loss_critic_type l2)."""
    lmbda: float = 0.9
    """BenchMARL: GAE lambda (algorithm.lmbda)."""
    hidden: int = 256
    """BenchMARL: width of the two Tanh hidden layers of the actor and of the critic (model mlp num_cells)."""

    def __post_init__(self):
        super().__post_init__()
        for name in ("frames_per_batch", "n_envs", "minibatch_iters", "minibatch_size", "hidden"):
            setattr(self, name, _as_int(name, getattr(self, name)))
            _check(getattr(self, name) >= 1, f"{name} must be >= 1, got {getattr(self, name)}")
        _coerce_floats(self, "lr", "adam_eps", "gamma", "clip_grad_val", "clip_epsilon", "entropy_coef",
                       "critic_coef", "lmbda")
        _check_positive(self, "lr", "adam_eps", "clip_grad_val")
        _check_open_unit(self, "clip_epsilon")
        _check_nonnegative(self, "entropy_coef", "critic_coef")
        _check(0 < self.gamma <= 1, f"gamma must be in (0, 1], got {self.gamma}")
        _check(0 <= self.lmbda <= 1, f"lmbda must be in [0, 1], got {self.lmbda}")
        _check(self.frames_per_batch % self.n_envs == 0,
               f"frames_per_batch ({self.frames_per_batch}) must be a multiple of n_envs ({self.n_envs})")

    def max_frames(self) -> int:
        """The training budget in the library's frames (BenchMARL's max_n_frames): ``episodes`` x 100 policy steps.
        BenchMARL runs ceil(max_n_frames / frames_per_batch) iterations: 20,000 episodes are 334 batches of 6,000,
        2,004,000 frames."""
        return self.episodes * POLICY_STEPS


# --- the MPC benchmark (DECISIONS.md §5): evaluation only, see repro.algos.mpc and docs/mpc.md -----------
HESSIANS = ("gauss-newton", "limited-memory", "exact")


@dataclass
class MPCConfig(RunConfig):
    ALGO: ClassVar[str] = algorithms.configured_by("MPCConfig")

    algo: str = ALGO
    """Algorithm: mpc (the paper's nonlinear MPC benchmark; evaluation only, nothing is trained)."""
    seed: int = 0
    """Run seed: seeds the MPC's prediction noise of the HDVs (see prediction_noise)."""
    reward: str = "global"
    """Reward reported as the env's training reward (the metrics use the global reward either way)."""
    tn: int | None = None
    """Safety supervisor: must be None (the MPC benchmark runs without it)."""
    episodes: int = 0
    """Training episodes: must be 0 (evaluation only)."""
    init_from: str | None = None
    """Curriculum parent: must be None (nothing is trained)."""
    backend: str = "fast"
    """Simulator backend: fast (the continuous-command path exists on the fast backend only)."""
    horizon: int = 15
    """Prediction horizon N in control intervals of 0.2 s (15 = 3 s)."""
    v_des: float = 25.0
    """Desired speed (m/s) of the desired-speed cost: the CAVs' initial speed level."""
    w_speed: float = 0.05
    """Weight of the desired-speed cost (v - v_des)^2 per node."""
    w_path: float = 0.5
    """Weight of the nominal-path cost (y - y_ref(x))^2 per node."""
    w_heading: float = 5.0
    """Weight of the heading cost (heading - path heading)^2 per node."""
    w_boundary: float = 500.0
    """Weight of the road-boundary cost (squared distance outside the drivable band) per node."""
    w_collision: float = 300.0
    """Weight of the collision-avoidance potential exp(-e^2) per other vehicle and node."""
    w_acc: float = 0.05
    """Weight of the acceleration effort acc^2."""
    w_steer: float = 5.0
    """Weight of the steering effort steer^2."""
    w_acc_rate: float = 0.1
    """Weight of the acceleration change between intervals (acc_t - acc_{t-1})^2."""
    w_steer_rate: float = 20.0
    """Weight of the steering change between intervals (steer_t - steer_{t-1})^2."""
    tau_front: float = 1.2
    """Time gap (s) of the collision ellipse toward a vehicle ahead: a_x = 5 m + tau_front x ego speed."""
    tau_rear: float = 0.6
    """Time gap (s) of the collision ellipse toward a vehicle behind: a_x = 5 m + tau_rear x its speed."""
    lateral_axis: float = 2.0
    """Lateral semi-axis a_y (m) of the collision ellipse."""
    merge_length: float = 40.0
    """Length (m) of the nominal path's half-cosine from the merge lane into the main lane, from x = 320."""
    end_softness: float = 1.0
    """Width (m) of the logistic step closing the merge lane at its end in the road-boundary cost."""
    acc_min: float = -6.0
    """Hard lower bound of the acceleration command (m/s^2; the vehicle's limit is -6)."""
    acc_max: float = 3.0
    """Hard upper bound of the acceleration command (m/s^2; IDM's comfortable acceleration)."""
    steer_max: float = 0.3
    """Hard bound of |steering| (rad; the vehicle's limit is pi/3)."""
    max_iter: int = 60
    """IPOPT iteration limit per NLP (the last iterate is used when it is reached)."""
    hessian: str = "gauss-newton"
    """IPOPT Hessian: gauss-newton (2 J^T J of the cost residuals, always positive semi-definite),
    limited-memory (L-BFGS) or exact (regularised heavily: the collision potential is strongly non-convex)."""
    tol: float = 1e-4
    """IPOPT convergence tolerance."""
    acceptable_tol: float = 1e-2
    """IPOPT acceptable tolerance (3 acceptable iterations stop it)."""
    prediction_noise: float = 0.05
    """Half-width of the U[1-a, 1+a] factors on the HDVs' predicted acceleration and steering (0 = none)."""

    def __post_init__(self):
        super().__post_init__()
        _check(self.backend == "fast", f"backend must be 'fast' (continuous commands), got {self.backend!r}")
        for name in ("horizon", "max_iter"):
            setattr(self, name, _as_int(name, getattr(self, name)))
        _coerce_floats(self, "v_des", "w_speed", "w_path", "w_heading", "w_boundary", "w_collision", "w_acc",
                       "w_steer", "w_acc_rate", "w_steer_rate", "tau_front", "tau_rear", "lateral_axis",
                       "merge_length", "end_softness", "acc_min", "acc_max", "steer_max", "tol", "acceptable_tol",
                       "prediction_noise")
        _check(self.horizon >= 1, f"horizon must be >= 1, got {self.horizon}")
        _check(self.max_iter >= 1, f"max_iter must be >= 1, got {self.max_iter}")
        _check_nonnegative(self, "w_speed", "w_path", "w_heading", "w_boundary", "w_collision", "w_acc", "w_steer",
                           "w_acc_rate", "w_steer_rate", "tau_front", "tau_rear")
        _check_positive(self, "lateral_axis", "merge_length", "end_softness", "steer_max", "tol", "acceptable_tol")
        _check(self.hessian in HESSIANS, f"hessian must be one of {', '.join(HESSIANS)}, got {self.hessian!r}")
        _check(self.acc_min < 0 < self.acc_max, f"need acc_min < 0 < acc_max, got {self.acc_min}, {self.acc_max}")
        _check(0 <= self.prediction_noise < 1, f"prediction_noise must be in [0, 1), got {self.prediction_noise}")


def __getattr__(name: str):
    if name == "CONFIGS":  # the trained algorithms' configs, from the one table (a plugin's included)
        return {algo: algorithms.get(algo).config_class() for algo in algorithms.TRAINED}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def config_class(algo: str):
    """The config class of ``algo``, evaluation-only ones included (ValueError naming the choices otherwise)."""
    return algorithms.get(algo).config_class()


def from_manifest(cls, config: dict):
    """``cls(**config)`` for a run manifest's ``config``: a field the manifest lacks (the run predates it) takes
    its :data:`LATER_FIELDS` value, the one the run had implicitly (e.g. a benchmark run made before the
    variants existed is ``coded``), not the field's current default."""
    import dataclasses

    names = {f.name for f in dataclasses.fields(cls)}
    return cls(**({k: v for k, v in LATER_FIELDS.items() if k in names} | config))


# --- validation shared by the configs --------------------------------------------------------------------
def _check_run_fields(cfg) -> None:
    """Coerce and check the fields every config has (the RunSpec key fields and init_from): the task's by
    :class:`repro.task.Task`, the algorithm's by its row of the table (supervisor allowed, learns)."""
    for name in ("seed", "episodes", "eval_every", "eval_episodes"):
        setattr(cfg, name, _as_int(name, getattr(cfg, name)))
    if cfg.init_from is not None:
        cfg.init_from = str(cfg.init_from)
    _check(cfg.algo == cfg.ALGO, f"unknown algo {cfg.algo!r}; choose one of {cfg.ALGO}")
    task = cfg.task  # validates the task's fields; their coerced values are kept
    for name, value in dataclasses.asdict(task).items():
        if hasattr(cfg, name):
            setattr(cfg, name, value)
    row = algorithms.get(cfg.algo)
    if not row.supervised:
        _check(not task.supervised, f"tn must be None for {cfg.algo}: the benchmarks run without the supervisor, "
                                    f"got {cfg.tn}")
    _check(cfg.seed >= 0, f"seed must be >= 0, got {cfg.seed}")
    if row.learns:
        _check(cfg.episodes >= 1, f"episodes must be >= 1, got {cfg.episodes}")
    else:
        _check(cfg.episodes == 0, f"episodes must be 0: {cfg.algo} is evaluation only, got {cfg.episodes}")
        _check(cfg.init_from is None, f"init_from must be None: {cfg.algo} has nothing to initialise")
    _check(cfg.eval_every >= 1, f"eval_every must be >= 1, got {cfg.eval_every}")
    n_eval = MAX_CAV_BY_LANES[task.lanes][cfg.mode] - EVAL_CAV_OFFSET_BY_LANES[task.lanes][cfg.mode] + 1
    _check(1 <= cfg.eval_episodes <= n_eval,
           f"eval_episodes must be in 1..{n_eval} for {cfg.mode}, got {cfg.eval_episodes}")
    _check(cfg.init_from is None or cfg.init_from.strip() != "", "init_from must be a run directory")


def _used(cfg, names) -> list[str]:
    """The ``names`` that apply to ``cfg`` (a variant's unused fields are None: nothing to check)."""
    unused = cfg.unused_fields()
    return [name for name in names if name not in unused]


def _coerce_floats(cfg, *names: str) -> None:
    for name in _used(cfg, names):
        setattr(cfg, name, _as_float(name, getattr(cfg, name)))


def _check_positive(cfg, *names: str) -> None:
    for name in _used(cfg, names):
        _check(getattr(cfg, name) > 0, f"{name} must be > 0, got {getattr(cfg, name)}")


def _check_nonnegative(cfg, *names: str) -> None:
    for name in _used(cfg, names):
        _check(getattr(cfg, name) >= 0, f"{name} must be >= 0, got {getattr(cfg, name)}")


def _check_open_unit(cfg, *names: str) -> None:
    for name in _used(cfg, names):
        _check(0 < getattr(cfg, name) < 1, f"{name} must be in (0, 1), got {getattr(cfg, name)}")


def _check_returns(cfg) -> None:
    _check(0 < cfg.gamma <= 1, f"gamma must be in (0, 1], got {cfg.gamma}")
    _check(cfg.reward_scale > 0, f"reward_scale must be > 0, got {cfg.reward_scale}")
