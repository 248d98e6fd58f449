"""Hyperparameters of the wrapped SB3 agents, and their per-task settings for the HWM envs.

Each dataclass holds the SB3 constructor arguments with SB3's own defaults, the policy's
`policy_kwargs` as typed fields, and the env plumbing rl-baselines3-zoo adds (`n_envs`,
`normalize`). The per-task settings live in `zoo/configs/agents/{ppo,sac}.yaml` (a `default:`
section plus one per task); `sb3_config_for("ppo", "walk")` reads them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from typing import Any, ClassVar, Literal

from hwm_agents.common.config import (
    for_task,
    from_dict,
    load_yaml,
    parse_overrides,
    task_sections,
)
from hwm_agents.common.device import DEVICES, check_seed
from hwm_envs import ENV_IDS

Activation = Literal["tanh", "relu", "elu", "leaky_relu", "gelu", "silu"]
# torch.nn class names, which rl-zoo's `policy_kwargs` strings spell as `nn.<Name>`.
ACTIVATIONS: dict[str, str] = {
    "tanh": "Tanh",
    "relu": "ReLU",
    "elu": "ELU",
    "leaky_relu": "LeakyReLU",
    "gelu": "GELU",
    "silu": "SiLU",
}
TASKS: tuple[str, ...] = tuple(task for task, _ in ENV_IDS.values())
ALGOS: tuple[str, ...] = ("ppo", "sac")


def _positive(config: Any, *keys: str) -> None:
    for key in keys:
        value = getattr(config, key)
        if value is not None and value <= 0:
            raise ValueError(f"{key} must be > 0, got {value}")


def _check_common(config: Any) -> None:
    """Checks every SB3 config shares: env plumbing, network shape, runtime."""
    _positive(config, "learning_rate", "batch_size", "n_envs", "clip_obs", "threads")
    if not 0.0 < config.gamma <= 1.0:
        raise ValueError(f"gamma must be in (0, 1], got {config.gamma}")
    for key in ("net_arch", "critic_net_arch"):
        sizes = getattr(config, key)
        if sizes is not None and any(size < 1 for size in sizes):
            raise ValueError(f"{key} layer sizes must be >= 1, got {list(sizes)}")
    if config.device not in DEVICES and not config.device.startswith("cuda:"):
        raise ValueError(f"device must be one of {DEVICES} or cuda:N, got {config.device!r}")
    check_seed(config.seed)


@dataclass(frozen=True)
class SB3PPOConfig:
    """`stable_baselines3.PPO` arguments (SB3 defaults) plus env plumbing and runtime."""

    # PPO (names and meanings as in SB3)
    learning_rate: float = 3e-4
    n_steps: int = 2048  # env steps per env per rollout; one update per n_steps * n_envs
    batch_size: int = 64  # minibatch size of each gradient step
    n_epochs: int = 10  # passes over each rollout
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    clip_range_vf: float | None = None  # None: the value function is not clipped
    normalize_advantage: bool = True
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    use_sde: bool = False  # state-dependent exploration (gSDE)
    sde_sample_freq: int = -1
    target_kl: float | None = None  # stop an update's epochs early above this KL
    # policy_kwargs
    net_arch: tuple[int, ...] = (64, 64)  # hidden layers of the policy
    critic_net_arch: tuple[int, ...] | None = None  # of the value function (None: net_arch)
    activation: Activation = "tanh"
    log_std_init: float = 0.0
    ortho_init: bool = True
    # environment
    n_envs: int = 1  # copies stepped in lockstep (DummyVecEnv); copies come from env.spec
    normalize: bool = False  # VecNormalize: running observation (and return) statistics
    norm_reward: bool = True  # with normalize: also scale rewards by the return's std
    clip_obs: float = 10.0  # with normalize: normalized observations are clipped to ±clip_obs
    # runtime
    device: str = "auto"
    threads: int | None = None  # torch CPU threads; None leaves torch's setting
    seed: int = 0

    SB3_KEYS: ClassVar[tuple[str, ...]] = (
        "learning_rate",
        "n_steps",
        "batch_size",
        "n_epochs",
        "gamma",
        "gae_lambda",
        "clip_range",
        "clip_range_vf",
        "normalize_advantage",
        "ent_coef",
        "vf_coef",
        "max_grad_norm",
        "use_sde",
        "sde_sample_freq",
        "target_kl",
    )

    def __post_init__(self) -> None:
        _check_common(self)
        _positive(
            self, "n_steps", "n_epochs", "clip_range", "clip_range_vf", "max_grad_norm", "target_kl"
        )
        if not 0.0 <= self.gae_lambda <= 1.0:
            raise ValueError(f"gae_lambda must be in [0, 1], got {self.gae_lambda}")
        if self.ent_coef < 0 or self.vf_coef < 0:
            raise ValueError(
                f"ent_coef and vf_coef must be >= 0, got {self.ent_coef}, {self.vf_coef}"
            )
        rollout = self.n_steps * self.n_envs
        if rollout < 2:
            raise ValueError(
                "n_steps * n_envs must be >= 2 (advantages are normalized per minibatch)"
            )
        if self.batch_size > rollout:
            raise ValueError(
                f"batch_size {self.batch_size} exceeds the rollout of n_steps * "
                f"n_envs = {rollout} steps; lower it or collect more"
            )

    def sb3_kwargs(self) -> dict[str, Any]:
        return {key: getattr(self, key) for key in self.SB3_KEYS}

    def policy_kwargs(self) -> dict[str, Any]:
        """`policy_kwargs` with the activation as its name (`ACTIVATIONS` maps it to torch)."""
        pi = list(self.net_arch)
        arch: Any = (
            pi if self.critic_net_arch is None else {"pi": pi, "vf": list(self.critic_net_arch)}
        )
        return {
            "net_arch": arch,
            "activation_fn": self.activation,
            "log_std_init": self.log_std_init,
            "ortho_init": self.ortho_init,
        }


@dataclass(frozen=True)
class SB3SACConfig:
    """`stable_baselines3.SAC` arguments (SB3 defaults) plus env plumbing and runtime."""

    # SAC (names and meanings as in SB3)
    learning_rate: float = 3e-4  # actor, critics and the entropy coefficient alike
    buffer_size: int = 1_000_000
    learning_starts: int = 100  # uniform random actions and no updates before this step
    batch_size: int = 256
    tau: float = 0.005  # Polyak rate of the target critics
    gamma: float = 0.99
    train_freq: int = 1  # env steps (per env) between updates
    gradient_steps: int = 1  # updates each time
    ent_coef: float | str = "auto"  # "auto" (learned from 1.0), "auto_<init>", or fixed
    target_update_interval: int = 1
    target_entropy: float | str = "auto"  # "auto": -action_dim
    use_sde: bool = False
    sde_sample_freq: int = -1
    use_sde_at_warmup: bool = False
    # policy_kwargs
    net_arch: tuple[int, ...] = (256, 256)  # hidden layers of the actor
    critic_net_arch: tuple[int, ...] | None = None  # of each Q network (None: net_arch)
    activation: Activation = "relu"
    log_std_init: float = -3.0  # only used with use_sde
    n_critics: int = 2
    # environment
    n_envs: int = 1
    normalize: bool = False
    norm_reward: bool = True
    clip_obs: float = 10.0
    # runtime
    device: str = "auto"
    threads: int | None = None
    seed: int = 0

    SB3_KEYS: ClassVar[tuple[str, ...]] = (
        "learning_rate",
        "buffer_size",
        "learning_starts",
        "batch_size",
        "tau",
        "gamma",
        "train_freq",
        "gradient_steps",
        "ent_coef",
        "target_update_interval",
        "target_entropy",
        "use_sde",
        "sde_sample_freq",
        "use_sde_at_warmup",
    )

    def __post_init__(self) -> None:
        _check_common(self)
        _positive(self, "buffer_size", "train_freq", "target_update_interval", "n_critics")
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts}")
        if self.gradient_steps == 0 or self.gradient_steps < -1:
            raise ValueError(
                f"gradient_steps must be >= 1 (or -1: as many as env steps), "
                f"got {self.gradient_steps}"
            )
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if self.buffer_size < self.n_envs:
            raise ValueError(f"buffer_size {self.buffer_size} is below n_envs {self.n_envs}")
        if isinstance(self.ent_coef, str):
            head, _, init = self.ent_coef.partition("_")
            if head != "auto" or (init and not _is_positive_number(init)):
                raise ValueError(
                    f"ent_coef must be a positive number, 'auto' or "
                    f"'auto_<initial value>', got {self.ent_coef!r}"
                )
        elif self.ent_coef <= 0:
            raise ValueError(f"ent_coef must be > 0, got {self.ent_coef}")
        if isinstance(self.target_entropy, str) and self.target_entropy != "auto":
            raise ValueError(
                f"target_entropy must be a number or 'auto', got {self.target_entropy!r}"
            )

    def sb3_kwargs(self) -> dict[str, Any]:
        return {key: getattr(self, key) for key in self.SB3_KEYS}

    def policy_kwargs(self) -> dict[str, Any]:
        """`policy_kwargs` with the activation as its name (`ACTIVATIONS` maps it to torch)."""
        pi = list(self.net_arch)
        arch: Any = (
            pi if self.critic_net_arch is None else {"pi": pi, "qf": list(self.critic_net_arch)}
        )
        return {
            "net_arch": arch,
            "activation_fn": self.activation,
            "log_std_init": self.log_std_init,
            "n_critics": self.n_critics,
        }


def _is_positive_number(text: str) -> bool:
    try:
        return float(text) > 0
    except ValueError:
        return False


CONFIGS: dict[str, type[SB3PPOConfig] | type[SB3SACConfig]] = {
    "ppo": SB3PPOConfig,
    "sac": SB3SACConfig,
}


def configs_root() -> Path:
    """The shipped `zoo/configs` folder (package data of `hwm_zoo`)."""
    return Path(str(files("hwm_zoo") / "configs"))


def agent_config_path(algo: str) -> Path:
    return configs_root() / "agents" / f"{_check_algo(algo)}.yaml"


def _check_algo(algo: str) -> str:
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
    return algo


def task_of(task_or_env_id: str) -> str:
    """'walk' or 'HWM-Walk-v0' → 'walk'."""
    if task_or_env_id in ENV_IDS:
        return ENV_IDS[task_or_env_id][0]
    if task_or_env_id not in TASKS:
        raise ValueError(
            f"unknown task {task_or_env_id!r}: use one of {TASKS} or an env id {sorted(ENV_IDS)}"
        )
    return task_or_env_id


def sb3_config_for(
    algo: str, task: str, overrides: Iterable[str] | Mapping[str, Any] = ()
) -> SB3PPOConfig | SB3SACConfig:
    """The config for `algo` on `task`: the YAML's `default:` section, then the task's, then
    `overrides` (a mapping or `key=value` strings), each validated against the dataclass."""
    cls = CONFIGS[_check_algo(algo)]
    merged = task_settings(algo, task)
    merged.update(overrides if isinstance(overrides, Mapping) else parse_overrides(overrides))
    return from_dict(cls, merged, where=f"{agent_config_path(algo)} [{task_of(task)}]")


def task_settings(algo: str, task: str) -> dict[str, Any]:
    """The YAML's settings for `algo` on `task` (a task or env id): `default:`, then the task's
    section. `hwm-zoo train ppo|sac` starts from them on an HWM env, as the leaderboard does."""
    path = agent_config_path(algo)
    return for_task(task_sections(path, load_yaml(path), TASKS), task_of(task))
