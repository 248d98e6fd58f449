"""TD-MPC2 behind the `Agent` protocol: latent MPPI planning, the official losses, CPU-first speed.

Faithful to `tdmpc2-reference.md` (commit `e9f5932` of the official code) with these documented
choices: the entropy term is the original code's (`b67b21c`, the form behind the published
curves), evaluation with `deterministic=True` takes the highest-weighted elite with a fixed noise
seed (the official eval draws an elite at random: `deterministic=False` without exploration noise
is not offered separately), terminations are handled per transition (issue #62 of the official
repo), and the Q ensemble evaluates only the members a call uses.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from hwm_agents.common.agent import (
    ActionRescaler,
    check_box_env,
    check_observation,
    read_agent_checkpoint,
)
from hwm_agents.common.buffer import EpisodeReplayBuffer
from hwm_agents.common.checkpoint import (
    load_optimizer_state,
    optimizer_state,
    restoring,
    save_checkpoint,
)
from hwm_agents.common.config import from_dict, to_dict
from hwm_agents.common.device import resolve_device, seed_everything, warn_if_bf16_is_emulated
from hwm_agents.common.evaluation import EvalResult
from hwm_agents.common.loop import ReplayAgent
from hwm_agents.common.math import RunningScale, TwoHot, soft_ce
from hwm_agents.tdmpc2.config import TDMPC2Config
from hwm_agents.tdmpc2.world_model import WorldModel

RUNTIME_KEYS = ("device", "compile", "bf16", "threads")  # may change between save and load
KIND = "tdmpc2"


def episode_length_of(env: gym.Env) -> int:
    spec = getattr(env, "spec", None)
    steps = getattr(spec, "max_episode_steps", None) if spec is not None else None
    return int(steps) if steps else 1000


class TDMPC2(ReplayAgent):
    """TD-MPC2 for any Gymnasium env with flat Box spaces (actions rescaled to [-1, 1]).

    `TDMPC2(env, config, **overrides)`: `config` a `TDMPC2Config` (default: the 5M model),
    keyword overrides replace its fields (validated). `extras` names per-transition vectors the
    buffer stores beside each transition (the MetaWorld agent stores `a_ref`).
    """

    KIND = KIND
    CONFIG: type[TDMPC2Config] = TDMPC2Config
    METRICS = (
        "loss",
        "pi_loss",
        "grad_norm",
        "consistency",
        "reward",
        "value",
        "termination",
        "pi_log_prob",
        "q_scale",
    )

    def __init__(
        self,
        env: gym.Env,
        config: TDMPC2Config | None = None,
        *,
        extras: dict[str, int] | None = None,
        **overrides: Any,
    ) -> None:
        obs_dim, action_dim = check_box_env(env)
        base = config if config is not None else self.CONFIG()
        if not isinstance(base, self.CONFIG):
            raise TypeError(f"config must be a {self.CONFIG.__name__}, got {type(base).__name__}")
        self.config = from_dict(self.CONFIG, {**to_dict(base), **overrides}) if overrides else base
        self.env = env
        self.obs_dim, self.action_dim = obs_dim, action_dim
        self.cfg = cfg = self.config.resolved(action_dim, episode_length_of(env))
        self.device = resolve_device(cfg.device)
        warn_if_bf16_is_emulated(cfg.bf16, self.device)
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        self.rng = seed_everything(cfg.seed)
        # Training noise and member draws come from one stream; deterministic acting reseeds a
        # second one per call, so evaluation never replays or disturbs the training stream.
        self.plan_generator = torch.Generator(device=self.device)
        self.plan_generator.manual_seed(cfg.seed)
        self.eval_generator = torch.Generator(device=self.device)
        self._generator = self.plan_generator
        self.model = WorldModel(cfg, obs_dim, action_dim).to(self.device).eval()
        m = self.model
        self.optim = torch.optim.Adam(
            [
                {"params": list(m.encoder.parameters()), "lr": cfg.lr * cfg.enc_lr_scale},
                {
                    "params": [
                        *m.dynamics.parameters(),
                        *m.reward.parameters(),
                        *(m.termination.parameters() if m.termination is not None else ()),
                        *m.Qs.parameters(),
                    ]
                },
            ],
            lr=cfg.lr,
        )
        self.pi_optim = torch.optim.Adam(m.pi.parameters(), lr=cfg.lr, eps=1e-5)
        self.scale = RunningScale(cfg.tau, self.device)
        self.two_hot = TwoHot(cfg.num_bins, cfg.vmin, cfg.vmax, self.device)
        self.rescaler = ActionRescaler(env.action_space)
        self.buffer = EpisodeReplayBuffer(cfg.buffer_size, obs_dim, action_dim, extras)
        self.rho = cfg.rho ** torch.arange(cfg.horizon + 1, device=self.device, dtype=torch.float32)
        self.seed = cfg.seed
        self._init_loop()
        self._prev_mean: torch.Tensor | None = None
        self._value = self._estimate_value
        self._model_loss = self._world_model_loss
        self._policy_loss = self._pi_loss
        if cfg.compile:
            self._value = torch.compile(self._estimate_value, dynamic=False)
            self._model_loss = torch.compile(self._world_model_loss, dynamic=False)
            self._policy_loss = torch.compile(self._pi_loss, dynamic=False)

    # --- helpers --------------------------------------------------------------------------------
    def _autocast(self) -> contextlib.AbstractContextManager:
        if not self.cfg.bf16:
            return contextlib.nullcontext()
        return torch.autocast(self.device.type, dtype=torch.bfloat16)

    def _randn(self, *shape: int) -> torch.Tensor:
        return torch.randn(*shape, device=self.device, generator=self._generator)

    def _pair(self) -> torch.Tensor:
        """Two random Q members, as the official code draws for every `min`/`avg` call."""
        if self.cfg.num_q == 2:
            return torch.arange(2, device=self.device)
        return torch.randperm(self.cfg.num_q, device=self.device, generator=self._generator)[:2]

    def _plan_members(self) -> torch.Tensor:
        """The Q members one planning iteration's values use: two random ones (the official
        avg), or every one when `plan_pessimism` needs their spread."""
        if self.cfg.plan_pessimism == 0:
            return self._pair()
        return torch.arange(self.cfg.num_q, device=self.device)

    def _q(
        self, z: torch.Tensor, a: torch.Tensor, members: torch.Tensor, **kw: bool
    ) -> torch.Tensor:
        """Decoded Q-values (k, ...) of `members` at (z, a), any leading shape."""
        lead = z.shape[:-1]
        logits = self.model.q_logits(
            z.reshape(-1, z.shape[-1]), a.reshape(-1, a.shape[-1]), members, **kw
        )
        return self.two_hot.decode(logits).view(len(members), *lead)

    # --- planning -------------------------------------------------------------------------------
    def reset(self) -> None:
        self._prev_mean = None

    def evaluate(
        self, env: gym.Env, episodes: int = 10, seed: int = 0, deterministic: bool = True
    ) -> EvalResult:
        """`Agent.evaluate`, keeping the warm start of the training episode it may interrupt
        (`learn` stops at exact step counts, mid-episode): the official loop evaluates at
        episode boundaries, so its next training step shifts its own last plan, not an
        evaluation episode's."""
        warm_start = self._prev_mean
        try:
            return super().evaluate(env, episodes, seed, deterministic)
        finally:
            self._prev_mean = warm_start

    def _estimate_value(
        self, z: torch.Tensor, actions: torch.Tensor, pi_noise: torch.Tensor, members: torch.Tensor
    ) -> torch.Tensor:
        """V = Σ_t γ^t R(z_t, a_t) + γ^H Q(z_H, a_H), masked after a predicted end, a_H π's
        sample (`_terminal_action`); Q is the members' mean, minus `plan_pessimism` times their
        std when that is > 0."""
        rewards, weight, q = self._value_parts(z, actions, pi_noise, members)
        return rewards + weight * q

    def _value_parts(
        self, z: torch.Tensor, actions: torch.Tensor, pi_noise: torch.Tensor, members: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """`_estimate_value`'s terms, per candidate: the discounted rewards, γ^H times the
        predicted survival, and the terminal Q (kept apart so a probe can see which one ranks)."""
        cfg, m = self.cfg, self.model
        value = torch.zeros(z.shape[0], device=z.device)
        alive = torch.ones_like(value)
        discount = 1.0
        for t in range(cfg.horizon):
            za = torch.cat([z, actions[t]], dim=-1)
            reward = self.two_hot.decode(m.reward(za))
            z = m.dynamics(za)
            value = value + discount * alive * reward
            discount *= cfg.discount
            if m.termination is not None:
                alive = alive * (m.termination_logit(z) <= 0).float()
        a = self._terminal_action(z, pi_noise)
        qs = self.two_hot.decode(m.Qs(torch.cat([z, a], dim=-1), members))
        q = qs.mean(0)
        if cfg.plan_pessimism > 0:
            q = q - cfg.plan_pessimism * qs.std(0)
        return value, discount * alive, q

    @torch.no_grad()
    def plan(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """MPPI in latent space (reference §3): one action in [-1, 1]^A for observation `obs`."""
        if not deterministic:
            return self._plan(obs, deterministic)
        self.eval_generator.manual_seed(self.cfg.seed)
        self._generator = self.eval_generator
        try:
            return self._plan(obs, deterministic)
        finally:
            self._generator = self.plan_generator

    def _plan(self, obs: torch.Tensor, deterministic: bool) -> torch.Tensor:
        cfg, m = self.cfg, self.model
        horizon, n, n_pi, n_elites = cfg.horizon, cfg.num_samples, cfg.num_pi_trajs, cfg.num_elites
        m.eval()  # planning runs the Qs without dropout
        with self._autocast():
            z = m.encode(obs.unsqueeze(0))
            actions = torch.empty(horizon, n, self.action_dim, device=self.device)
            if n_pi:
                pz = z.expand(n_pi, -1)
                for t in range(horizon):
                    a = m.policy(pz, self._randn(n_pi, self.action_dim))[0]
                    actions[t, :n_pi] = self._feasible(a)
                    if t < horizon - 1:
                        pz = m.next(pz, actions[t, :n_pi])
            fixed = n_pi
            guide = self._guide_candidates()
            if guide is not None:  # (H, k, A) sequences kept through every iteration, like π's
                fixed = n_pi + guide.shape[1]
                if fixed >= n:
                    raise ValueError(
                        f"{fixed} fixed candidates leave no room among num_samples={n}"
                    )
                actions[:, n_pi:fixed] = self._feasible(guide)
            z = z.expand(n, -1)
            mean = torch.zeros(horizon, self.action_dim, device=self.device)
            if self._prev_mean is not None:
                mean[:-1] = self._prev_mean[1:]
            std = torch.full_like(mean, cfg.max_std)
            for _ in range(cfg.iterations):
                noise = self._randn(horizon, n - fixed, self.action_dim)
                actions[:, fixed:] = self._feasible(mean.unsqueeze(1) + std.unsqueeze(1) * noise)
                pi_noise = self._randn(n, self.action_dim)
                value = self._value(z, actions, pi_noise, self._plan_members())
                value = value.float().nan_to_num(0.0)
                penalty = self._plan_penalty(actions, value)
                if penalty is not None:
                    value = value - penalty
                elite_value, elite_idx = value.topk(n_elites)
                elites = actions[:, elite_idx]
                score = torch.softmax(cfg.temperature * elite_value, dim=0)
                weights = score.view(1, -1, 1)
                mean = (weights * elites).sum(1)
                std = (weights * (elites - mean.unsqueeze(1)).pow(2)).sum(1).sqrt()
                std = std.clamp(cfg.min_std, cfg.max_std)
        if deterministic:
            k = int(score.argmax())
        else:
            k = int(torch.multinomial(score, 1, generator=self._generator))
        action = elites[0, k]
        if not deterministic:
            action = action + std[0] * self._randn(self.action_dim)
        self._prev_mean = mean
        return self._feasible(action)

    def _terminal_action(self, z: torch.Tensor, pi_noise: torch.Tensor) -> torch.Tensor:
        """The action at which MPPI's candidates are valued at the horizon's end: π's sample
        (hook: the MetaWorld agent's a_ref, when its critic evaluates the experts)."""
        return self.model.policy(z, pi_noise)[0]

    def _guide_candidates(self) -> torch.Tensor | None:
        """Action sequences (H, k, A) MPPI must weigh besides π's (the MetaWorld agent's fused
        experts); None here."""
        return None

    def _feasible(self, actions: torch.Tensor) -> torch.Tensor:
        """`actions` (…, A) moved into the set MPPI may sample and act in: [-1, 1]^A here (the
        MetaWorld agent's trust region around a_ref). Elites, and so MPPI's mean, stay in it."""
        return actions.clamp(-1, 1)

    def _plan_penalty(self, actions: torch.Tensor, value: torch.Tensor) -> torch.Tensor | None:
        """A cost (n,) MPPI subtracts from each candidate's value (n,) (the MetaWorld agent's
        distance to a_ref); None here."""
        return None

    @torch.no_grad()
    def act_normalized(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """An action in [-1, 1]^A (the agent's own units)."""
        x = torch.as_tensor(check_observation(obs, self.obs_dim), device=self.device)
        act = self.plan if self.cfg.mpc else self.policy_action
        action = act(x, deterministic)
        return action.float().cpu().numpy()

    @torch.no_grad()
    def policy_action(self, obs: torch.Tensor, deterministic: bool = True) -> torch.Tensor:
        """The policy prior's action at observation `obs` (obs_dim,), without planning: tanh(μ(z))
        or, not deterministic, a sample (what `mpc=False` acts with)."""
        self.model.eval()
        with self._autocast():
            sample, mean, _ = self.model.policy(self.model.encode(obs.unsqueeze(0)))
        return (mean if deterministic else sample)[0]

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return self.rescaler.to_env(self.act_normalized(obs, deterministic))

    # --- learning -------------------------------------------------------------------------------
    def _world_model_loss(
        self,
        obs: torch.Tensor,
        action: torch.Tensor,
        reward: torch.Tensor,
        terminated: torch.Tensor,
        members: torch.Tensor,
        next_action: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """The total model loss (20 cons + 0.1 rew + 0.1 val + 1 term), the rollout latents,
        and the terms. Inputs are time-major: obs (H+1, B, ·), the rest (H, B, ·).
        `next_action` (H, B, A): the actions the TD target bootstraps from at obs[1:] (NaN
        rows: π's sample, as everywhere without it)."""
        cfg, m = self.cfg, self.model
        horizon = cfg.horizon
        rho = self.rho[:horizon]
        with torch.no_grad():
            next_z = m.encode(obs[1:])
            next_a, _, _ = m.policy(next_z)
            if next_action is not None:
                next_a = torch.where(next_action.isnan(), next_a, next_action.to(next_a.dtype))
            target_q = self._q(next_z, next_a, members, target=True).min(0).values
            td_target = reward + cfg.discount * (1 - terminated) * target_q
        z = m.encode(obs[0])
        zs = [z]
        for t in range(horizon):
            z = m.next(z, action[t])
            zs.append(z)
        zs_all = torch.stack(zs)  # (H+1, B, L)
        consistency = ((zs_all[1:].float() - next_z.float()).pow(2).mean((1, 2)) * rho).mean()
        za = torch.cat([zs_all[:-1], action], dim=-1)
        reward_logits = m.reward(za).float()
        reward_loss = (soft_ce(reward_logits, self.two_hot.encode(reward)).mean(1) * rho).mean()
        q_logits = m.Qs(za.reshape(-1, za.shape[-1])).float()
        q_logits = q_logits.view(cfg.num_q, horizon, -1, cfg.num_bins)
        value_ce = soft_ce(q_logits, self.two_hot.encode(td_target).unsqueeze(0))
        value_loss = (value_ce.mean(2) * rho).sum(1).mean() / horizon
        terms = {"consistency": consistency, "reward": reward_loss, "value": value_loss}
        total = (
            cfg.consistency_coef * consistency
            + cfg.reward_coef * reward_loss
            + cfg.value_coef * value_loss
        )
        if m.termination is not None:
            logits = m.termination_logit(zs_all[1:]).float()
            terms["termination"] = F.binary_cross_entropy_with_logits(logits, terminated)
            total = total + cfg.termination_coef * terms["termination"]
        return total, zs_all, terms

    def _pi_loss(
        self, zs: torch.Tensor, members: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """L_π = mean_t ρ^t mean_b(α log π − Q/S), Q the mean of two parameter-detached members."""
        loss, terms, _ = self._pi_objective(zs, members)
        return loss, terms

    def _pi_objective(
        self, zs: torch.Tensor, members: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor], torch.Tensor]:
        """`_pi_loss`'s loss and terms, and π's mean action tanh(μ) at zs (for subclasses that
        add terms on it without a second forward pass)."""
        a, mean, log_prob = self.model.policy(zs)
        q = self._q(zs, a, members, detach=True).mean(0)  # (H+1, B)
        self.scale.update(q[0])
        q = q / self.scale.value
        loss = ((self.cfg.entropy_coef * log_prob.float() - q).mean(1) * self.rho).mean()
        return loss, {"pi_log_prob": log_prob.mean(), "q_scale": self.scale.value}, mean

    def _tensor_batch(self, batch: Any) -> tuple[torch.Tensor, ...]:
        def t(x: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(x).to(self.device, non_blocking=True)

        return t(batch.obs), t(batch.actions), t(batch.rewards), t(batch.terminated)

    def update(self) -> dict[str, float]:
        """One gradient step of the world model and one of the policy prior (reference §2)."""
        cfg, m = self.cfg, self.model
        by_episode = cfg.replay_sampling == "episodes"
        batch = self.buffer.sample(cfg.batch_size, cfg.horizon, self.rng, by_episode)
        obs, action, reward, terminated = self._tensor_batch(batch)
        m.train()
        with self._autocast():
            total, zs, terms = self._model_loss(
                obs, action, reward, terminated, self._pair(), self._bootstrap_actions(batch)
            )
        self.optim.zero_grad(set_to_none=True)
        total.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(
            [p for g in self.optim.param_groups for p in g["params"]], cfg.grad_clip_norm
        )
        self.optim.step()
        with self._autocast():
            pi_loss, pi_terms = self._policy_loss(
                zs.detach(), self._pair(), *self._policy_loss_inputs(batch)
            )
        self.pi_optim.zero_grad(set_to_none=True)
        pi_loss.backward()
        torch.nn.utils.clip_grad_norm_(m.pi.parameters(), cfg.grad_clip_norm)
        self.pi_optim.step()
        m.update_targets(cfg.tau)
        extra = self._after_update(batch, zs.detach())
        m.eval()
        self.num_updates += 1
        return {
            "loss": float(total.detach()),
            "pi_loss": float(pi_loss.detach()),
            "grad_norm": float(grad_norm),
            **{k: float(v.detach()) for k, v in {**terms, **pi_terms}.items()},
            **extra,
        }

    def _policy_loss_inputs(self, batch: Any) -> tuple[torch.Tensor, ...]:
        """Extra arguments of `_pi_loss` taken from the batch (hook; none here)."""
        return ()

    def _bootstrap_actions(self, batch: Any) -> torch.Tensor | None:
        """The actions (H, B, A) the TD target takes at the batch's next states (hook: the
        MetaWorld agent's stored next a_ref); None: π's samples, TD-MPC2's."""
        return None

    def _after_update(self, batch: Any, zs: torch.Tensor) -> dict[str, float]:
        """Runs after each model and policy step with the batch and its detached rollout
        latents (hook: the MetaWorld agent trains its gate here); returns extra metrics."""
        return {}

    def _seed_action(self) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, self.action_dim).astype(np.float32)

    def _collect_action(self, obs: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The action to take while learning and the extras to store (hook for subclasses)."""
        if self.num_timesteps < self.cfg.seed_steps:
            return self._seed_action(), {}
        return self.act_normalized(obs, deterministic=False), {}

    def _updates_due(self) -> int:
        """`pretrain_updates` when the seed phase ends, then `utd` per step."""
        cfg = self.cfg
        if self.num_timesteps == cfg.seed_steps:
            return cfg.pretrain_updates
        return cfg.utd if self.num_timesteps > cfg.seed_steps else 0

    # --- checkpoints ----------------------------------------------------------------------------
    def save(self, path: str | Path, include_buffer: bool = True) -> Path:
        """Weights, target Qs, optimizers, Q scale, counters and (optionally) the buffer."""
        return save_checkpoint(path, *self._checkpoint_state(include_buffer))

    def _checkpoint_state(self, include_buffer: bool) -> tuple[dict[str, Any], dict[str, Any]]:
        """(tensors, meta) of `save`; subclasses add theirs."""
        tensors: dict[str, Any] = {f"model/{k}": v for k, v in self.model.state_dict().items()}
        tensors.update({f"target/{i}": p for i, p in enumerate(self.model.target_params)})
        opt_t, opt_meta = optimizer_state("optim", self.optim)
        pi_t, pi_meta = optimizer_state("pi_optim", self.pi_optim)
        tensors.update(opt_t)
        tensors.update(pi_t)
        tensors["scale"] = self.scale.value
        tensors["plan_rng"] = self.plan_generator.get_state()
        common, meta = self._replay_state(include_buffer)
        tensors.update(common)
        meta.update(
            optim=opt_meta,
            pi_optim=pi_meta,
            extras={k: v.shape[1] for k, v in self.buffer.extras.items()},
        )
        return tensors, meta

    @classmethod
    def load(cls, path: str | Path, env: gym.Env, **runtime: Any) -> TDMPC2:
        """Rebuild from `save()`; `runtime` may change device/compile/bf16/threads only."""
        return cls._load(path, env, runtime, extras=None)

    @classmethod
    def _load(cls, path: str | Path, env: gym.Env, runtime: dict[str, Any], **init: Any) -> Any:
        """Read, check and rebuild: `init` goes to the constructor (extras=None takes the
        checkpoint's)."""
        tensors, meta = read_agent_checkpoint(
            path, cls.KIND, env, runtime, RUNTIME_KEYS, ("config", "optim", "pi_optim")
        )
        config = from_dict(cls.CONFIG, {**cls._saved_config(meta), **runtime})
        if "extras" in init and init["extras"] is None:
            init["extras"] = meta.get("extras") or None
        agent = cls(env, config, **init)
        with restoring(path):
            agent._restore(tensors, meta)
        return agent

    @classmethod
    def _saved_config(cls, meta: dict[str, Any]) -> dict[str, Any]:
        """The config fields a checkpoint rebuilds the agent with (hook)."""
        return meta["config"]

    def _restore(self, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
        device = self.device
        self.model.load_state_dict(
            {k[len("model/") :]: v for k, v in tensors.items() if k.startswith("model/")}
        )
        for i, p in enumerate(self.model.target_params):
            p.copy_(tensors[f"target/{i}"])
        load_optimizer_state("optim", self.optim, tensors, meta["optim"])
        load_optimizer_state("pi_optim", self.pi_optim, tensors, meta["pi_optim"])
        self.scale.value.copy_(tensors["scale"].to(device))
        self.plan_generator.set_state(tensors["plan_rng"])
        self._restore_replay_state(tensors, meta)

    def __repr__(self) -> str:
        params = sum(p.numel() for p in self.model.parameters())
        return (
            f"TDMPC2({self.cfg.model_size}: {params / 1e6:.2f}M params, mpc={self.cfg.mpc}, "
            f"samples={self.cfg.num_samples}, iterations={self.cfg.iterations}, "
            f"device={self.device}, steps={self.num_timesteps})"
        )
