"""TD-MPC2 hyperparameters: the official code's defaults (`tdmpc2-reference.md`), by name.

`None` fields are derived: model dimensions from `model_size`, planning from `planning` (the
faithful defaults or the CPU preset), the discount from the episode length, the seed phase
from the episode length, and MPPI iterations from the action dimension (+2 when A >= 20).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from hwm_agents.common.config import check_numbers

# enc_dim, mlp_dim, latent_dim, num_enc_layers, num_q (common/__init__.py MODEL_SIZE)
MODEL_SIZES: dict[str, tuple[int, int, int, int, int]] = {
    "1M": (256, 384, 128, 2, 2),
    "5M": (256, 512, 512, 2, 5),
    "19M": (1024, 1024, 768, 3, 5),
    "48M": (1792, 1792, 768, 4, 5),
    "317M": (4096, 4096, 1376, 5, 8),
}

# num_samples, num_elites, num_pi_trajs, iterations (None: 6, or 8 when A >= 20)
PLANNING_PRESETS: dict[str, tuple[int, int, int, int | None]] = {
    "faithful": (512, 64, 24, None),
    # CPU preset: a quarter of the samples and 4 iterations (~6x fewer planning FLOPs); elites
    # and policy trajectories keep their share of the population.
    "cpu": (128, 16, 6, 4),
}
REPLAY_SAMPLING = ("windows", "episodes")


@dataclass(frozen=True)
class TDMPC2Config:
    # model
    model_size: Literal["1M", "5M", "19M", "48M", "317M"] = "5M"
    enc_dim: int | None = None
    mlp_dim: int | None = None
    latent_dim: int | None = None
    num_enc_layers: int | None = None
    num_q: int | None = None
    simnorm_dim: int = 8
    dropout: float = 0.01
    num_bins: int = 101
    vmin: float = -10.0
    vmax: float = 10.0
    log_std_min: float = -10.0
    log_std_max: float = 2.0
    episodic: bool = True  # termination head + masked TD targets (HWM envs end on falls)
    # optimisation
    lr: float = 3e-4
    enc_lr_scale: float = 0.3
    grad_clip_norm: float = 20.0
    batch_size: int = 256
    horizon: int = 3
    rho: float = 0.5
    consistency_coef: float = 20.0
    reward_coef: float = 0.1
    value_coef: float = 0.1
    termination_coef: float = 1.0
    entropy_coef: float = 1e-4
    tau: float = 0.01
    discount: float | None = None
    discount_min: float = 0.95
    discount_max: float = 0.995
    # planning
    mpc: bool = True
    planning: Literal["faithful", "cpu"] = "faithful"
    iterations: int | None = None
    num_samples: int | None = None
    num_elites: int | None = None
    num_pi_trajs: int | None = None
    min_std: float = 0.05
    max_std: float = 2.0
    temperature: float = 0.5
    # κ ≥ 0: MPPI scores a candidate's terminal Q as mean − κ·std over every Q member, so values
    # the ensemble disagrees on (off the replayed data) count less; 0 is the official average of
    # two random members
    plan_pessimism: float = 0.0
    # data
    seed_steps: int | None = None
    pretrain_updates: int | None = None  # updates run at the end of the seed phase
    utd: int = 1  # gradient updates per env step
    buffer_size: int = 1_000_000
    # "windows": uniform over every stored window, the episode in progress included (what the
    # reference runs used); "episodes": the official buffer's sampling, finished episodes only,
    # an episode uniformly, then a window in it (`EpisodeReplayBuffer.sample(by_episode=True)`)
    replay_sampling: Literal["windows", "episodes"] = "windows"
    # runtime
    device: str = "auto"
    compile: bool = False
    bf16: bool = False  # bf16 autocast (pays with AMX/AVX512-BF16 or a GPU; emulated elsewhere)
    threads: int | None = None  # torch CPU threads; None leaves torch's setting
    seed: int = 0

    def __post_init__(self) -> None:
        for key, choices in (
            ("model_size", MODEL_SIZES),
            ("planning", PLANNING_PRESETS),
            ("replay_sampling", REPLAY_SAMPLING),
        ):
            value = getattr(self, key)
            if value not in choices:
                raise ValueError(f"{key} must be one of {list(choices)}, got {value!r}")
        check_numbers(
            self,
            positive=("lr", "grad_clip_norm", "temperature", "min_std", "enc_lr_scale"),
            nonnegative=(
                "consistency_coef",
                "reward_coef",
                "value_coef",
                "termination_coef",
                "entropy_coef",
            ),
        )
        for low, high in (
            ("min_std", "max_std"),
            ("vmin", "vmax"),
            ("log_std_min", "log_std_max"),
            ("discount_min", "discount_max"),
        ):
            if not getattr(self, low) < getattr(self, high):
                raise ValueError(
                    f"{low} ({getattr(self, low)}) must be below {high} ({getattr(self, high)})"
                )
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if not 0.0 < self.rho <= 1.0:
            raise ValueError(f"rho must be in (0, 1], got {self.rho}")
        if not (self.discount_min > 0.0 and self.discount_max < 1.0):
            raise ValueError("discount_min and discount_max must lie in (0, 1)")
        for key in ("num_pi_trajs", "pretrain_updates"):
            value = getattr(self, key)
            if value is not None and value < 0:
                raise ValueError(f"{key} must be >= 0, got {value}")
        positive = ("simnorm_dim", "num_bins", "batch_size", "horizon", "buffer_size", "utd")
        for key in positive:
            if getattr(self, key) < 1:
                raise ValueError(f"{key} must be >= 1, got {getattr(self, key)}")
        for key in (
            "enc_dim",
            "mlp_dim",
            "latent_dim",
            "num_enc_layers",
            "num_q",
            "iterations",
            "num_samples",
            "num_elites",
            "seed_steps",
            "threads",
        ):
            value = getattr(self, key)
            if value is not None and value < 1:
                raise ValueError(f"{key} must be >= 1, got {value}")
        if self.num_q is not None and self.num_q < 2:
            raise ValueError("num_q must be >= 2 (targets and the policy use two members)")
        if self.latent_dim is not None and self.latent_dim % self.simnorm_dim:
            raise ValueError(
                f"latent_dim {self.latent_dim} must be a multiple of simnorm_dim {self.simnorm_dim}"
            )
        if not self.plan_pessimism >= 0.0:
            raise ValueError(f"plan_pessimism must be >= 0, got {self.plan_pessimism}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if self.discount is not None and not 0.0 < self.discount < 1.0:
            raise ValueError(f"discount must be in (0, 1), got {self.discount}")

    def resolved(self, action_dim: int, episode_length: int) -> TDMPC2Config:
        """Every `None` field filled in for an env with these dimensions."""
        enc, mlp, latent, layers, num_q = MODEL_SIZES[self.model_size]
        samples, elites, pi_trajs, iterations = PLANNING_PRESETS[self.planning]
        if iterations is None:
            iterations = 6 + 2 * (action_dim >= 20)
        horizon_steps = episode_length / 5
        discount = (
            self.discount
            if self.discount is not None
            else min(max((horizon_steps - 1) / horizon_steps, self.discount_min), self.discount_max)
        )
        seed_steps = (
            self.seed_steps if self.seed_steps is not None else max(1000, 5 * episode_length)
        )
        cfg = replace(
            self,
            enc_dim=self.enc_dim or enc,
            mlp_dim=self.mlp_dim or mlp,
            latent_dim=self.latent_dim or latent,
            num_enc_layers=self.num_enc_layers or layers,
            num_q=self.num_q or num_q,
            iterations=self.iterations or iterations,
            num_samples=self.num_samples or samples,
            num_elites=self.num_elites or elites,
            num_pi_trajs=pi_trajs if self.num_pi_trajs is None else self.num_pi_trajs,
            discount=discount,
            seed_steps=seed_steps,
            pretrain_updates=seed_steps if self.pretrain_updates is None else self.pretrain_updates,
        )
        if cfg.num_elites > cfg.num_samples:
            raise ValueError(f"num_elites {cfg.num_elites} exceeds num_samples {cfg.num_samples}")
        if cfg.num_pi_trajs >= cfg.num_samples:
            raise ValueError(
                f"num_pi_trajs {cfg.num_pi_trajs} must be below num_samples {cfg.num_samples}"
            )
        return cfg
