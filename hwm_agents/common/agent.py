"""The protocol every agent offers, so the leaderboard and other people's code treat them alike.

agent = TDMPC2(env, config)
agent.learn(total_steps, callback=...)      # continues where a loaded agent stopped
action = agent.act(obs, deterministic=True)
agent.save(path); TDMPC2.load(path, env)    # safetensors + JSON; nothing is unpickled
agent.evaluate(env, episodes)               # -> EvalResult(returns, lengths, successes)
"""

from __future__ import annotations

import abc
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from hwm_agents.common.evaluation import EvalResult, run_episodes


@dataclass
class TrainEvent:
    """What a `learn()` callback sees after each finished episode (return False to stop)."""

    step: int
    episode: int
    episode_return: float
    episode_length: int
    metrics: dict[str, float] = field(default_factory=dict)


Callback = Callable[["Agent", TrainEvent], bool | None]


def check_box_env(env: gym.Env) -> tuple[int, int]:
    """(obs_dim, action_dim) of an env with flat Box spaces and finite action bounds."""
    obs_space, act_space = env.observation_space, env.action_space
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise TypeError(f"needs a flat Box observation space, got {obs_space}")
    if not isinstance(act_space, gym.spaces.Box) or len(act_space.shape) != 1:
        raise TypeError(f"needs a flat Box action space, got {act_space}")
    if not (np.all(np.isfinite(act_space.low)) and np.all(np.isfinite(act_space.high))):
        raise ValueError(f"the action space must be bounded, got {act_space}")
    return int(obs_space.shape[0]), int(act_space.shape[0])


class OtherEnvWarning(UserWarning):
    """A checkpoint loaded for another env id than it was trained on, with the same dimensions
    (HWM-Stand, -Walk and -Run share theirs): right for transfer, a mix-up otherwise."""


def env_id_of(env: gym.Env) -> str | None:
    """The registered id of `env` (None for an env made without gym.make)."""
    spec = getattr(env, "spec", None)
    return getattr(spec, "id", None)


def check_observation(obs: Any, obs_dim: int) -> np.ndarray:
    """`obs` as a float32 vector, refused with a clear error unless it has shape (obs_dim,) and
    is finite: planning and filtering would turn a NaN into a plausible-looking action."""
    x = np.asarray(obs, dtype=np.float32)
    if x.shape != (obs_dim,):
        raise ValueError(f"obs has shape {x.shape}; this agent takes ({obs_dim},)")
    if not np.all(np.isfinite(x)):
        raise ValueError("obs contains NaN or inf")
    return x


class ActionRescaler:
    """Agents act in [-1, 1]^A; this maps to and from the env's Box bounds."""

    def __init__(self, space: gym.spaces.Box) -> None:
        self.low = space.low.astype(np.float32)
        self.high = space.high.astype(np.float32)
        self.dtype = space.dtype

    def to_env(self, action: np.ndarray) -> np.ndarray:
        action = np.clip(action, -1.0, 1.0)
        return (self.low + (action + 1.0) * 0.5 * (self.high - self.low)).astype(self.dtype)

    def from_env(self, action: np.ndarray) -> np.ndarray:
        return (
            2.0 * (np.asarray(action, np.float32) - self.low) / (self.high - self.low) - 1.0
        ).astype(np.float32)


class Agent(abc.ABC):
    """Base of every agent: `learn`, `act`, `save`, `load`, `evaluate` (see the module doc)."""

    env: gym.Env
    num_timesteps: int
    # True where `save(path, include_buffer=False)` exists and resuming from such a checkpoint
    # refills the replay buffer before updating: a finished job then drops it (zoo.train).
    REFILLS_BUFFER_ON_RESUME: ClassVar[bool] = False

    @abc.abstractmethod
    def learn(
        self,
        total_steps: int,
        callback: Callback | None = None,
        log_dir: str | Path | None = None,
        progress: bool = False,
    ) -> Agent:
        """Train until `total_steps` env steps in all (counting steps before a save/load)."""

    @abc.abstractmethod
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """An action in the env's units for one observation."""

    @abc.abstractmethod
    def save(self, path: str | Path) -> Path:
        """Write a checkpoint (safetensors + JSON); returns the JSON path."""

    @classmethod
    @abc.abstractmethod
    def load(cls, path: str | Path, env: gym.Env, **kwargs: Any) -> Agent:
        """Rebuild an agent from `save()` output, bound to `env` (its spaces must match)."""

    def reset(self) -> None:
        """Forget per-episode state (e.g. a planner's warm start); called before each episode."""
        return None  # stateless agents have nothing to forget

    def evaluate(
        self, env: gym.Env, episodes: int = 10, seed: int = 0, deterministic: bool = True
    ) -> EvalResult:
        """Per-episode returns, lengths and successes over `episodes` seeded episodes."""
        return run_episodes(
            env, lambda obs: self.act(obs, deterministic), episodes, seed, reset=self.reset
        )


def check_total_steps(total_steps: Any) -> int:
    if not isinstance(total_steps, int) or isinstance(total_steps, bool) or total_steps < 0:
        raise ValueError(f"total_steps must be a non-negative integer, got {total_steps!r}")
    return total_steps


def read_agent_checkpoint(
    path: str | Path,
    kind: str,
    env: gym.Env,
    runtime: dict[str, Any],
    runtime_keys: tuple[str, ...],
    required: tuple[str, ...] = (),
) -> tuple[dict, dict[str, Any]]:
    """The (tensors, meta) of an agent checkpoint, checked before anything is rebuilt: only
    `runtime_keys` may be overridden at load, the file must be a `kind` checkpoint holding the
    `required` meta keys, and `env` must have the obs/action dimensions it was trained with."""
    from hwm_agents.common.checkpoint import CheckpointError, load_checkpoint

    unknown = set(runtime) - set(runtime_keys)
    if unknown:
        raise TypeError(
            f"load() takes only runtime options {runtime_keys}, got "
            f"{sorted(unknown)}; other settings are fixed by the checkpoint"
        )
    tensors, meta = load_checkpoint(path)
    # another agent's checkpoint lacks this one's `required` keys: name its kind instead
    if "kind" in meta and meta["kind"] != kind:
        raise ValueError(f"{path} is a {meta['kind']!r} checkpoint, not {kind!r}")
    missing = [key for key in ("kind", "obs_dim", "action_dim", *required) if key not in meta]
    if missing:
        raise CheckpointError(f"{path} is not an agent checkpoint: it lacks {missing}")
    dims, saved = check_box_env(env), (meta["obs_dim"], meta["action_dim"])
    if dims != tuple(saved):
        raise ValueError(
            f"{path} was trained with obs/action dims {tuple(saved)}; this env has {dims}"
        )
    trained_on, here = meta.get("env_id"), env_id_of(env)  # (older checkpoints lack it)
    if trained_on and here and trained_on != here:
        warnings.warn(
            f"{path} was trained on {trained_on}; loading it for {here}",
            OtherEnvWarning,
            stacklevel=3,
        )
    return tensors, meta
