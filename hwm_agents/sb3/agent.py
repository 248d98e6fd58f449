"""Stable-Baselines3 PPO and SAC behind the `Agent` protocol, checkpointed without pickle.

    agent = SB3PPO(env, sb3_config_for("ppo", "walk"))
    agent.learn(1_000_000, callback=..., log_dir="runs/ppo-walk")
    SB3PPO.load(agent.save("runs/ppo-walk/ckpt"), env).evaluate(eval_env, episodes=10)

The SB3 model trains on a `DummyVecEnv` of `n_envs` monitored copies of `env` (the first is
`env` itself, the others `gym.make(env.spec)`), optionally inside `VecNormalize`. A checkpoint
holds the policy's state_dict (SAC's includes the target critics), every optimizer, SAC's
entropy coefficient, the normalization statistics, the step counters and (SAC, by default) the
replay buffer; `load` rebuilds the model from the saved config and copies the tensors in — no
`PPO.load`, nothing unpickled. A resumed run continues the step count; the env and sampling RNG
streams restart, so it is not bit-identical to an unbroken one.

PPO learns in whole rollouts of `n_steps * n_envs` steps, as in SB3, so `learn(total_steps)` may
overshoot `total_steps` by up to one rollout; SAC stops at `total_steps` (to within `n_envs`).
Evaluate on a separate env instance: `env` holds the training episode in progress.
"""

from __future__ import annotations

import abc
import math
import time
import warnings
from functools import partial
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from hwm_agents.common.agent import (
    Agent,
    Callback,
    TrainEvent,
    check_box_env,
    check_observation,
    check_total_steps,
    env_id_of,
    read_agent_checkpoint,
)
from hwm_agents.common.checkpoint import (
    CheckpointError,
    load_optimizer_state,
    optimizer_state,
    restoring,
    save_checkpoint,
)
from hwm_agents.common.config import from_dict, to_dict
from hwm_agents.common.device import resolve_device
from hwm_agents.common.logging import CSVLogger, Progress
from hwm_agents.common.normalization import load_normalizer_state, normalizer_state
from hwm_agents.sb3.config import ACTIVATIONS, SB3PPOConfig, SB3SACConfig


def without_log_files(model: BaseAlgorithm) -> BaseAlgorithm:
    """`model` with a logger that has no outputs. SB3's default logger makes a new
    $TMPDIR/SB3-<time> folder on every `learn()` call, even at verbose=0; this one prints and
    writes nothing, and keeps the latest "train/*" values readable in `name_to_value`."""
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


RUNTIME_KEYS = ("device", "threads")  # may change between save and load
BUFFER_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
META_KEYS = (
    "kind",
    "config",
    "obs_dim",
    "action_dim",
    "action_low",
    "action_high",
    "num_timesteps",
    "num_episodes",
    "num_updates",
    "optimizers",
    "normalizer",
)


def _box(low: Any, high: Any) -> str:
    """`[-1, 1]^19` for uniform bounds, else the two lists."""
    low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)
    if np.all(low == low[0]) and np.all(high == high[0]):
        return f"[{low[0]:g}, {high[0]:g}]^{low.size}"
    return f"[{low.tolist()}, {high.tolist()}]"


def _monitored_copy(spec: gym.envs.registration.EnvSpec) -> gym.Env:
    return Monitor(gym.make(spec))


class _EpisodeEvents(BaseCallback):
    """Turns SB3's per-step callback into the protocol's per-episode one, with the CSV log."""

    def __init__(
        self,
        agent: SB3Agent,
        callback: Callback | None,
        logger: CSVLogger | None,
        progress: Progress,
    ) -> None:
        super().__init__()
        self.agent, self.user_callback, self.csv, self.progress = agent, callback, logger, progress
        self.started = time.time()
        self.stopped = False

    def _on_step(self) -> bool:
        agent = self.agent
        self.progress.update(len(self.locals["dones"]))
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if not done or "episode" not in info:
                continue
            agent.num_episodes += 1
            metrics = agent.train_metrics()
            event = TrainEvent(
                int(self.model.num_timesteps),
                agent.num_episodes,
                float(info["episode"]["r"]),
                int(info["episode"]["l"]),
                metrics,
            )
            if self.csv is not None:
                self.csv.log(
                    {
                        "step": event.step,
                        "episode": event.episode,
                        "return": event.episode_return,
                        "length": event.episode_length,
                        "wall_s": time.time() - self.started,
                        **{k: metrics.get(k, math.nan) for k in agent.METRICS},
                    }
                )
            self.progress.update(0, ret=event.episode_return)
            if self.user_callback is not None and self.user_callback(agent, event) is False:
                self.stopped = True
        return not self.stopped


class SB3Agent(Agent):
    """What PPO and SAC share: env wrapping, learn/act, checkpoints. Subclasses name the
    algorithm, its config and the tensors beyond the policy that a checkpoint must hold."""

    KIND: ClassVar[str]
    CONFIG: ClassVar[type[SB3PPOConfig] | type[SB3SACConfig]]
    ALGORITHM: ClassVar[type[BaseAlgorithm]]
    METRICS: ClassVar[tuple[str, ...]]  # train.csv columns beyond step/episode/return/...

    def __init__(
        self, env: gym.Env, config: SB3PPOConfig | SB3SACConfig | None = None, **overrides: Any
    ) -> None:
        self.obs_dim, self.action_dim = check_box_env(env)
        base = config if config is not None else self.CONFIG()
        if not isinstance(base, self.CONFIG):
            raise TypeError(f"config must be a {self.CONFIG.__name__}, got {type(base).__name__}")
        self.config = from_dict(self.CONFIG, {**to_dict(base), **overrides}) if overrides else base
        cfg = self.config
        self.env = env
        self._told_overshoot = False  # whether learn() has said it overshoots a budget
        self.device = resolve_device(cfg.device)
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        self.vec_env = self._vectorize(env)
        self.normalizer = self.vec_env if isinstance(self.vec_env, VecNormalize) else None
        policy_kwargs = cfg.policy_kwargs()
        policy_kwargs["activation_fn"] = getattr(torch.nn, ACTIVATIONS[cfg.activation])
        self.model = self.ALGORITHM(
            "MlpPolicy",
            self.vec_env,
            policy_kwargs=policy_kwargs,
            seed=cfg.seed,
            device=self.device,
            verbose=0,
            **cfg.sb3_kwargs(),
        )  # seeds python, numpy, torch, envs
        without_log_files(self.model)  # its "train/*" values feed the per-episode metrics
        self.num_episodes = 0

    def _vectorize(self, env: gym.Env) -> VecEnv:
        cfg = self.config
        if cfg.n_envs > 1 and env.spec is None:
            raise ValueError(
                f"n_envs={cfg.n_envs} needs copies of the env, made from env.spec; "
                "this env has no spec (build it with gym.make) — or use n_envs=1"
            )
        factories = [lambda: Monitor(env)]
        factories += [partial(_monitored_copy, env.spec)] * (cfg.n_envs - 1)
        vec_env: VecEnv = DummyVecEnv(factories)
        if cfg.normalize:
            vec_env = VecNormalize(
                vec_env,
                norm_obs=True,
                norm_reward=cfg.norm_reward,
                clip_obs=cfg.clip_obs,
                gamma=cfg.gamma,
            )
        return vec_env

    @property
    def num_timesteps(self) -> int:  # type: ignore[override]
        return int(self.model.num_timesteps)

    # --- acting and learning --------------------------------------------------------------------
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """SB3's `predict` on the normalized observation; the action is in the env's units
        (PPO's Gaussian sample clipped to the bounds, SAC's squashed sample rescaled)."""
        x = check_observation(obs, self.obs_dim)
        if self.normalizer is not None:
            x = self.normalizer.normalize_obs(x).astype(np.float32)
        action, _ = self.model.predict(x, deterministic=deterministic)
        return action

    def train_metrics(self) -> dict[str, float]:
        """The latest values SB3 recorded under `train/` (empty before the first update)."""
        return {
            key[len("train/") :]: float(value)
            for key, value in self.model.logger.name_to_value.items()
            if key.startswith("train/") and key[len("train/") :] in self.METRICS
        }

    def learn(
        self,
        total_steps: int,
        callback: Callback | None = None,
        log_dir: str | Path | None = None,
        progress: bool = False,
    ) -> SB3Agent:
        """Train until `total_steps` env steps in all; `callback(agent, event)` after each
        finished episode (False stops); `log_dir/train.csv` gets a row per episode."""
        check_total_steps(total_steps)
        remaining = total_steps - self.num_timesteps
        if remaining <= 0:
            return self
        chunk = self._steps_per_collection()
        if remaining % chunk and not self._told_overshoot:  # (once: a job calls learn often)
            # SB3 stops after the collection that reaches the budget
            self._told_overshoot = True
            warnings.warn(
                f"{self.KIND} collects {chunk} env steps at a time: {remaining} more asked, "
                f"{-(-remaining // chunk) * chunk} will run",
                stacklevel=2,
            )
        logger = CSVLogger(Path(log_dir) / "train.csv") if log_dir is not None else None
        bar = Progress(total_steps, self.num_timesteps, progress, self.KIND)
        events = _EpisodeEvents(self, callback, logger, bar)
        try:
            self.model.learn(
                remaining, callback=events, log_interval=None, reset_num_timesteps=False
            )
        finally:
            bar.close()
        if events.stopped:
            # SB3 returns before it records the last step's observation; start afresh next time
            # rather than from that stale observation.
            self.model._last_obs = None
        return self

    def _steps_per_collection(self) -> int:
        """Env steps SB3 collects between two looks at the budget (every env steps once)."""
        return self.config.n_envs

    # --- checkpoints ----------------------------------------------------------------------------
    @abc.abstractmethod
    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """The model's optimizers by checkpoint name."""

    def _state(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """The checkpoint's tensors and JSON meta: policy, optimizers, statistics, counters."""
        tensors: dict[str, Any] = {
            f"policy/{k}": v for k, v in self.model.policy.state_dict().items()
        }
        space = self.env.action_space
        meta: dict[str, Any] = {
            "kind": self.KIND,
            "config": to_dict(self.config),
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
            "env_id": env_id_of(self.env),
            "action_low": space.low.tolist(),
            "action_high": space.high.tolist(),
            "num_timesteps": self.num_timesteps,
            "num_episodes": self.num_episodes,
            "num_updates": int(self.model._n_updates),
            "optimizers": {},
            "normalizer": None,
        }
        for name, optimizer in self._optimizers().items():
            opt_tensors, meta["optimizers"][name] = optimizer_state(name, optimizer)
            tensors.update(opt_tensors)
        if self.normalizer is not None:
            norm_tensors, meta["normalizer"] = normalizer_state(self.normalizer)
            tensors.update(norm_tensors)
        return tensors, meta

    def save(self, path: str | Path) -> Path:
        """Write the checkpoint (see the module doc); returns the JSON path."""
        return save_checkpoint(path, *self._state())

    @classmethod
    def load(cls, path: str | Path, env: gym.Env, **runtime: Any) -> SB3Agent:
        """Rebuild from `save()` bound to `env`; `runtime` may change device/threads only."""
        tensors, meta = read_agent_checkpoint(path, cls.KIND, env, runtime, RUNTIME_KEYS, META_KEYS)
        space = env.action_space
        if not (
            np.allclose(space.low, meta["action_low"])
            and np.allclose(space.high, meta["action_high"])
        ):
            raise ValueError(
                f"{path} was trained with actions in "
                f"{_box(meta['action_low'], meta['action_high'])}; this env's are "
                f"in {_box(space.low, space.high)}"
            )
        agent = cls(env, from_dict(cls.CONFIG, {**meta["config"], **runtime}))
        agent._restore(tensors, meta, path)
        return agent

    def _restore(
        self, tensors: dict[str, torch.Tensor], meta: dict[str, Any], path: str | Path
    ) -> None:
        policy = {k[len("policy/") :]: v for k, v in tensors.items() if k.startswith("policy/")}
        with restoring(path):
            self.model.policy.load_state_dict(policy)
            for name, optimizer in self._optimizers().items():
                load_optimizer_state(name, optimizer, tensors, meta["optimizers"][name])
        if self.normalizer is not None:
            load_normalizer_state(self.normalizer, tensors, meta["normalizer"])
        self.model.num_timesteps = int(meta["num_timesteps"])
        self.model._n_updates = int(meta["num_updates"])
        self.num_episodes = int(meta["num_episodes"])
        # New episode seeds, so a resumed run does not replay the first run's episodes.
        self.vec_env.seed(self.config.seed + self.num_timesteps)

    def __repr__(self) -> str:
        params = sum(p.numel() for p in self.model.policy.parameters())
        return (
            f"{type(self).__name__}({params / 1e3:.1f}k params, n_envs={self.config.n_envs}, "
            f"normalize={self.config.normalize}, device={self.device}, "
            f"steps={self.num_timesteps})"
        )


class SB3PPO(SB3Agent):
    """SB3 PPO (`SB3PPOConfig`); the checkpoint adds the Adam state of the policy."""

    KIND = "sb3-ppo"
    CONFIG = SB3PPOConfig
    ALGORITHM = PPO
    METRICS = (
        "loss",
        "policy_gradient_loss",
        "value_loss",
        "entropy_loss",
        "approx_kl",
        "clip_fraction",
        "explained_variance",
        "std",
    )

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"optimizer": self.model.policy.optimizer}

    def _steps_per_collection(self) -> int:
        return self.config.n_steps * self.config.n_envs  # whole rollouts


def _act_at_random_only_before(model: SAC, step: int) -> None:
    """SB3 acts uniformly at random while `num_timesteps < model.learning_starts`, the attribute
    that also delays the updates; this makes the random actions stop at `step` instead."""
    sample = model._sample_action

    def sample_action(learning_starts: int, *args: Any, **kwargs: Any) -> Any:
        return sample(min(learning_starts, step), *args, **kwargs)

    model._sample_action = sample_action


class SB3SAC(SB3Agent):
    """SB3 SAC (`SB3SACConfig`); the checkpoint adds the actor, critic and entropy-coefficient
    optimizers, the learned log entropy coefficient and (by default) the replay buffer."""

    KIND = "sb3-sac"
    CONFIG = SB3SACConfig
    ALGORITHM = SAC
    # a checkpoint without the buffer waits `learning_starts` steps before updating again (the
    # policy acting, not random actions)
    REFILLS_BUFFER_ON_RESUME: ClassVar[bool] = True
    METRICS = ("actor_loss", "critic_loss", "ent_coef", "ent_coef_loss")

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        model = self.model
        optimizers = {
            "actor_optimizer": model.actor.optimizer,
            "critic_optimizer": model.critic.optimizer,
        }
        if model.ent_coef_optimizer is not None:
            optimizers["ent_coef_optimizer"] = model.ent_coef_optimizer
        return optimizers

    def save(self, path: str | Path, include_buffer: bool = True) -> Path:
        """As `SB3Agent.save`, plus the replay buffer's filled part unless `include_buffer` is
        False (a small checkpoint to deploy; resuming from it refills the buffer first)."""
        tensors, meta = self._state()
        model = self.model
        if model.log_ent_coef is not None:
            tensors["log_ent_coef"] = model.log_ent_coef
        meta["buffer"] = None
        if include_buffer:
            buffer = model.replay_buffer
            filled = buffer.buffer_size if buffer.full else buffer.pos
            for name in BUFFER_FIELDS:
                tensors[f"buffer/{name}"] = getattr(buffer, name)[:filled]
            meta["buffer"] = {
                "pos": int(buffer.pos),
                "full": bool(buffer.full),
                "size": int(buffer.buffer_size),
            }
        return save_checkpoint(path, tensors, meta)

    def _restore(
        self, tensors: dict[str, torch.Tensor], meta: dict[str, Any], path: str | Path
    ) -> None:
        super()._restore(tensors, meta, path)
        model = self.model
        if model.log_ent_coef is not None:
            with torch.no_grad():  # in place: the entropy optimizer holds this very tensor
                model.log_ent_coef.copy_(tensors["log_ent_coef"].to(model.log_ent_coef.device))
        record = meta.get("buffer")
        if record is None:
            # Without the buffer, updates wait until `learning_starts` new transitions are in,
            # as at the start of a run, instead of overfitting the first few; the trained policy
            # acts meanwhile (SB3 reads the same attribute to act at random until then).
            model.learning_starts = self.num_timesteps + self.config.learning_starts
            _act_at_random_only_before(model, self.config.learning_starts)
            return
        buffer = model.replay_buffer
        if record["size"] != buffer.buffer_size:
            raise CheckpointError(
                f"{path} holds a replay buffer of {record['size']} slots; "
                f"this config makes {buffer.buffer_size}"
            )
        for name in BUFFER_FIELDS:
            array = tensors[f"buffer/{name}"].numpy()
            getattr(buffer, name)[: len(array)] = array
        buffer.pos, buffer.full = int(record["pos"]), bool(record["full"])
