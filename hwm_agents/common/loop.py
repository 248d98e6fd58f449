"""The collect-and-update loop of the replay-based agents (TD-MPC2, DreamerV3, MetaWorld).

An agent supplies its action choice, its update and when updates are due; this loop owns the
episode bookkeeping: env resets with per-episode seeds, the replay buffer, step/episode counters,
the per-episode CSV row, the progress bar and the `learn()` callback. An episode in progress
survives between `learn()` calls, so a job can train in chunks.
"""

from __future__ import annotations

import abc
import math
import time
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from hwm_agents.common.agent import (
    ActionRescaler,
    Agent,
    Callback,
    TrainEvent,
    check_total_steps,
    env_id_of,
)
from hwm_agents.common.buffer import EpisodeReplayBuffer
from hwm_agents.common.config import to_dict
from hwm_agents.common.logging import CSVLogger, Progress

EPISODE_SEED_STRIDE = 100_003  # episode k of seed s resets with s * stride + k


class ReplayAgent(Agent):
    """Base of agents that learn from an `EpisodeReplayBuffer` filled by their own env."""

    KIND: ClassVar[str]
    METRICS: ClassVar[tuple[str, ...]]  # train.csv loss columns (NaN before the first update)

    env: gym.Env
    config: Any  # the agent's config dataclass, as constructed (before `resolved`)
    obs_dim: int
    action_dim: int
    rng: np.random.Generator
    buffer: EpisodeReplayBuffer
    rescaler: ActionRescaler
    seed: int
    num_timesteps: int
    num_episodes: int
    num_updates: int

    def _init_loop(self) -> None:
        self.num_timesteps = self.num_episodes = self.num_updates = 0
        self._obs: np.ndarray | None = None  # the observation of an episode in progress
        self._episode_return, self._episode_length = 0.0, 0

    @abc.abstractmethod
    def _collect_action(self, obs: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The action in [-1, 1]^A to take while learning, and the extras the buffer stores."""

    @abc.abstractmethod
    def _updates_due(self) -> int:
        """How many updates to run after the env step just counted."""

    @abc.abstractmethod
    def update(self) -> dict[str, float]:
        """One gradient update; returns its losses and diagnostics."""

    def _on_episode_start(self, obs: np.ndarray) -> None:
        """Called with the first observation of every training episode."""
        self.reset()

    def learn(
        self,
        total_steps: int,
        callback: Callback | None = None,
        log_dir: str | Path | None = None,
        progress: bool = False,
    ) -> ReplayAgent:
        """Collect and update until `total_steps` env steps in all."""
        check_total_steps(total_steps)
        logger = CSVLogger(Path(log_dir) / "train.csv") if log_dir is not None else None
        bar = Progress(total_steps, self.num_timesteps, progress, self.KIND)
        sums: dict[str, float] = {}
        count = 0
        started = time.time()
        try:
            while self.num_timesteps < total_steps:
                if self._obs is None:
                    self._obs, _ = self.env.reset(
                        seed=self.seed * EPISODE_SEED_STRIDE + self.num_episodes
                    )
                    self.buffer.start_episode(self._obs)
                    self._on_episode_start(self._obs)
                    self._episode_return, self._episode_length = 0.0, 0
                action, extras = self._collect_action(self._obs)
                next_obs, reward, terminated, truncated, _ = self.env.step(
                    self.rescaler.to_env(action)
                )
                self.buffer.add(action, float(reward), bool(terminated), next_obs, **extras)
                self.num_timesteps += 1
                self._episode_return += float(reward)
                self._episode_length += 1
                self._obs = next_obs
                for _ in range(self._updates_due()):
                    for key, value in self.update().items():
                        sums[key] = sums.get(key, 0.0) + value
                    count += 1
                bar.update(1)
                if not (terminated or truncated):
                    continue
                self.buffer.end_episode()
                self._obs = None
                self.num_episodes += 1
                metrics = {k: v / count for k, v in sums.items()} if count else {}
                event = TrainEvent(
                    self.num_timesteps,
                    self.num_episodes,
                    self._episode_return,
                    self._episode_length,
                    metrics,
                )
                if logger is not None:
                    logger.log(self._episode_row(event, time.time() - started))
                bar.update(0, ret=self._episode_return)
                sums, count = {}, 0
                if callback is not None and callback(self, event) is False:
                    break
        finally:
            bar.close()
        return self

    def _episode_row(self, event: TrainEvent, wall_s: float) -> dict[str, Any]:
        return {
            "step": event.step,
            "episode": event.episode,
            "return": event.episode_return,
            "length": event.episode_length,
            "updates": self.num_updates,
            "wall_s": wall_s,
            **{k: event.metrics.get(k, math.nan) for k in self.METRICS},
        }

    def _replay_state(self, include_buffer: bool) -> tuple[dict[str, Any], dict[str, Any]]:
        """What every replay agent checkpoints besides its networks: kind, config, dimensions,
        counters, RNG streams and (optionally) the buffer, as (tensors, meta)."""
        tensors: dict[str, Any] = {"torch_rng": torch.get_rng_state()}
        meta: dict[str, Any] = {
            "kind": self.KIND,
            "config": to_dict(self.config),
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
            "env_id": env_id_of(self.env),
            "num_timesteps": self.num_timesteps,
            "num_updates": self.num_updates,
            "num_episodes": self.num_episodes,
            "rng": self.rng.bit_generator.state,
            "buffer": None,
        }
        if include_buffer:
            arrays, meta["buffer"] = self.buffer.state()
            tensors.update({f"buffer/{k}": v for k, v in arrays.items()})
        return tensors, meta

    def _restore_replay_state(self, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
        """Inverse of `_replay_state`; the episode in progress is not saved: learning starts one."""
        torch.set_rng_state(tensors["torch_rng"])
        self.rng.bit_generator.state = meta["rng"]
        self.num_timesteps = int(meta["num_timesteps"])
        self.num_updates = int(meta["num_updates"])
        self.num_episodes = int(meta["num_episodes"])
        if meta.get("buffer"):
            arrays = {
                k[len("buffer/") :]: v.numpy()
                for k, v in tensors.items()
                if k.startswith("buffer/")
            }
            self.buffer.load_state(arrays, meta["buffer"])
        self._obs = None
