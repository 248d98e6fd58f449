"""DreamerV3-lite hyperparameters: V1 (`84ecf19`) defaults from `dreamerv3-reference.md`, by name.

`None` fields are filled from the `preset` (model size, replay ratio, prefill, imagination
starts); every other default is the reference's V1 value. `resolved()` returns the config with
every `None` replaced, which is what the agent runs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Literal

# deter, units, classes, layers, train_ratio, prefill_steps, imag_starts, batch_size, seq_len,
# model_lr, actor_lr, critic_lr.  "tiny" exists for tests and smoke runs: it learns Pendulum-v1
# in about a minute of one core, which takes larger learning rates than V1's; "small" is the
# CPU default (the reference's "lite-A": deter 512, units 256, 32x16 latents, 256 imagination
# starts); "medium" is the size of HumanoidBench's DreamerV3 (deter 1024, units 640, 3 layers,
# train_ratio 64) and wants a GPU.
PRESETS: dict[str, dict[str, Any]] = {
    "tiny": dict(
        deter=128,
        units=64,
        classes=4,
        layers=1,
        train_ratio=128.0,
        prefill_steps=400,
        imag_starts=128,
        batch_size=16,
        seq_len=32,
        model_lr=1e-3,
        actor_lr=3e-4,
        critic_lr=1e-3,
    ),
    "small": dict(
        deter=512,
        units=256,
        classes=16,
        layers=2,
        train_ratio=256.0,
        prefill_steps=1024,
        imag_starts=256,
        batch_size=16,
        seq_len=64,
        model_lr=1e-4,
        actor_lr=3e-5,
        critic_lr=3e-5,
    ),
    "medium": dict(
        deter=1024,
        units=640,
        classes=32,
        layers=3,
        train_ratio=64.0,
        prefill_steps=1024,
        imag_starts=1024,
        batch_size=16,
        seq_len=64,
        model_lr=1e-4,
        actor_lr=3e-5,
        critic_lr=3e-5,
    ),
}


@dataclass(frozen=True)
class DreamerConfig:
    preset: Literal["tiny", "small", "medium"] = "small"
    # model (None: from the preset)
    deter: int | None = None  # GRU state size
    units: int | None = None  # width of every hidden layer
    stoch: int = 32  # number of categorical latents
    classes: int | None = None  # classes per latent
    layers: int | None = None  # hidden layers of the encoder, decoder and every head
    unimix: float = 0.01  # uniform mixture on the latent (and nothing else: actions are Normal)
    num_bins: int = 255  # two-hot bins of the reward and value heads, uniform in symlog space
    vmin: float = -20.0
    vmax: float = 20.0
    # world model loss
    free_nats: float = 1.0  # free bits: KL terms are clipped below at this many nats
    dyn_scale: float = 0.5
    rep_scale: float = 0.1
    rec_scale: float = 1.0
    reward_scale: float = 1.0
    cont_scale: float = 1.0
    # behaviour
    imag_horizon: int = 15
    imag_starts: int | None = None  # posterior states imagination starts from (>= B·T: all)
    discount: float = 0.997  # 1 - 1/333
    return_lambda: float = 0.95
    entropy_coef: float = 3e-4
    retnorm_decay: float = 0.99  # EMA decay of the return percentiles
    retnorm_low: float = 5.0  # percentiles whose spread normalises advantages
    retnorm_high: float = 95.0
    retnorm_limit: float = 1.0  # S = max(limit, P95 - P5): small returns are not scaled up
    slow_critic_fraction: float = 0.02  # EMA rate of the slow critic, every update
    slowreg: float = 1.0  # weight of the cross-entropy towards the slow critic
    min_std: float = 0.1
    max_std: float = 1.0
    # optimisation (V1: three Adams with global-norm clipping)
    model_lr: float | None = None
    actor_lr: float | None = None
    critic_lr: float | None = None
    model_eps: float = 1e-8
    ac_eps: float = 1e-5
    model_grad_clip: float = 1000.0
    actor_grad_clip: float = 100.0
    critic_grad_clip: float = 100.0
    # data
    batch_size: int | None = None  # sequences per update
    seq_len: int | None = None  # steps per sequence
    train_ratio: float | None = None  # replayed steps per env step; updates = ratio / (B·T)
    prefill_steps: int | None = None  # uniform-random actions before the first update
    pretrain_updates: int = 0  # extra updates run once when the prefill ends (NM512: 100)
    buffer_size: int = 1_000_000
    # runtime
    device: str = "auto"
    bf16: bool = False  # bf16 autocast (pays with AMX/AVX512-BF16 or a GPU; emulated elsewhere)
    threads: int | None = None  # torch CPU threads; None leaves torch's setting
    seed: int = 0

    def __post_init__(self) -> None:
        for key in ("stoch", "num_bins", "imag_horizon", "buffer_size"):
            if getattr(self, key) < 1:
                raise ValueError(f"{key} must be >= 1, got {getattr(self, key)}")
        for key in ("deter", "units", "classes", "layers", "imag_starts", "batch_size", "threads"):
            value = getattr(self, key)
            if value is not None and value < 1:
                raise ValueError(f"{key} must be >= 1, got {value}")
        if self.classes is not None and self.classes < 2:
            raise ValueError(f"classes must be >= 2, got {self.classes}")
        if self.seq_len is not None and self.seq_len < 2:
            raise ValueError(f"seq_len must be >= 2 (one transition at least), got {self.seq_len}")
        for key in ("prefill_steps", "pretrain_updates"):
            value = getattr(self, key)
            if value is not None and value < 0:
                raise ValueError(f"{key} must be >= 0, got {value}")
        if self.train_ratio is not None and not self.train_ratio > 0:
            raise ValueError(f"train_ratio must be > 0, got {self.train_ratio}")
        for key in ("model_lr", "actor_lr", "critic_lr"):
            value = getattr(self, key)
            if value is not None and not value > 0:
                raise ValueError(f"{key} must be > 0, got {value}")
        for key in ("discount", "retnorm_decay"):
            if not 0.0 < getattr(self, key) < 1.0:
                raise ValueError(f"{key} must be in (0, 1), got {getattr(self, key)}")
        for key in ("unimix", "return_lambda", "slow_critic_fraction"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ValueError(f"{key} must be in [0, 1], got {getattr(self, key)}")
        if not 0.0 <= self.retnorm_low < self.retnorm_high <= 100.0:
            raise ValueError(
                f"need 0 <= retnorm_low < retnorm_high <= 100, got "
                f"{self.retnorm_low}, {self.retnorm_high}"
            )
        if not 0.0 < self.min_std < self.max_std:
            raise ValueError(f"need 0 < min_std < max_std, got {self.min_std}, {self.max_std}")
        if not self.vmin < self.vmax or self.num_bins < 2:
            raise ValueError(
                f"need vmin < vmax and num_bins >= 2, got {self.vmin}, {self.vmax}, {self.num_bins}"
            )

    def resolved(self) -> DreamerConfig:
        """Every `None` field filled in from the preset."""
        preset = PRESETS[self.preset]
        return replace(
            self, **{key: value for key, value in preset.items() if getattr(self, key) is None}
        )

    @property
    def updates_per_step(self) -> float:
        """Gradient updates per env step: train_ratio / (batch_size · seq_len)."""
        cfg = self.resolved()
        return cfg.train_ratio / (cfg.batch_size * cfg.seq_len)
