"""DreamerV3-lite behind the `Agent` protocol: V1-style (`84ecf19`) for vector observations.

Kept from the reference (`dreamerv3-reference.md`): the RSSM (GRU with LayerNorm and update
bias −1, learned initial state, 32 categorical latents, 1% unimix, straight-through samples),
KL balancing (dyn 0.5, rep 0.1) with 1 free nat, symlog inputs and a symlog-MSE decoder, two-hot
reward and value heads on 255 symlog bins with zero-initialised outputs, a continue head,
LayerNorm + SiLU everywhere, 15-step imagination from replayed posterior states, λ-returns
(γ 0.997, λ 0.95), percentile return normalisation (P5–P95, EMA 0.99, max(1, S)), entropy 3e-4,
the slow-critic regulariser (EMA 0.02 per update, weight 1), actor gradients by backpropagation
through the learned dynamics (V1's choice for continuous actions), V1's three Adams with global
norm clipping (1e-4/1000 for the model, 3e-5/100 for actor and critic), a random prefill and
the `train_ratio` rule (updates per env step = train_ratio / (B·T)).

What "lite" drops or changes, relative to V1:
- Sizes: presets `tiny`/`small`/`medium` (see `config.PRESETS`); the vector encoder and decoder
  use the preset's units and layers instead of V1's incidental 5×1024.
- Imagination starts from `imag_starts` posterior states drawn at random from the batch (256 in
  `small`) instead of all B·T = 1024: the rollout and its backward pass are most of the cost.
- One env, no parallel env processes; no image paths; no bf16 by default (optional autocast).
- Replay sequences start from the learned initial state with a zero action (NM512), not from
  V1's carried-over latent, and are padded past an episode's end
  (`EpisodeReplayBuffer.sample_sequences`).
- `tiny` trains with larger learning rates than V1 (it is a smoke-test size).
Evaluation with `deterministic=True` takes the posterior's mode and the action mean (V1 samples
the latent in evaluation too); `deterministic=False` samples both.
"""

from __future__ import annotations

import contextlib
import copy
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
from hwm_agents.common.buffer import EpisodeReplayBuffer, SequenceBatch
from hwm_agents.common.checkpoint import (
    load_optimizer_state,
    optimizer_state,
    restoring,
    save_checkpoint,
)
from hwm_agents.common.config import from_dict, to_dict
from hwm_agents.common.device import resolve_device, seed_everything, warn_if_bf16_is_emulated
from hwm_agents.common.loop import ReplayAgent
from hwm_agents.common.math import TwoHot, soft_ce, symlog
from hwm_agents.dreamer.config import DreamerConfig
from hwm_agents.dreamer.losses import ReturnNormalizer, kl_losses, lambda_return
from hwm_agents.dreamer.networks import Actor, Head, WorldModel, feature, normal_entropy

RUNTIME_KEYS = ("device", "bf16", "threads")  # may change between save and load
KIND = "dreamerv3"


class DreamerV3(ReplayAgent):
    """DreamerV3-lite for any Gymnasium env with flat Box spaces (actions rescaled to [-1, 1]).

    `DreamerV3(env, config, **overrides)`: `config` a `DreamerConfig` (default: the `small`
    preset), keyword overrides replace its fields (validated), e.g.
    `DreamerV3(env, preset="tiny", train_ratio=64)`.
    """

    KIND = KIND
    METRICS = (
        "model_loss",
        "actor_loss",
        "critic_loss",
        "rec",
        "reward",
        "cont",
        "kl",
        "imag_return",
        "return_scale",
        "entropy",
        "value",
    )

    def __init__(self, env: gym.Env, config: DreamerConfig | None = None, **overrides: Any) -> None:
        obs_dim, action_dim = check_box_env(env)
        base = config if config is not None else DreamerConfig()
        if not isinstance(base, DreamerConfig):
            raise TypeError(f"config must be a DreamerConfig, got {type(base).__name__}")
        self.config = (
            from_dict(DreamerConfig, {**to_dict(base), **overrides}) if overrides else base
        )
        self.env = env
        self.obs_dim, self.action_dim = obs_dim, action_dim
        self.cfg = cfg = self.config.resolved()
        self.device = resolve_device(cfg.device)
        warn_if_bf16_is_emulated(cfg.bf16, self.device)
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        self.rng = seed_everything(cfg.seed)
        self.model = WorldModel(cfg, obs_dim, action_dim).to(self.device)
        feat = self.model.feat_dim
        self.actor = Actor(feat, action_dim, cfg.units, cfg.layers, cfg.min_std, cfg.max_std).to(
            self.device
        )
        self.critic = Head(feat, cfg.num_bins, cfg.units, cfg.layers, outscale=0.0).to(self.device)
        self.slow_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.model_optim = torch.optim.Adam(
            self.model.parameters(), lr=cfg.model_lr, eps=cfg.model_eps
        )
        self.actor_optim = torch.optim.Adam(
            self.actor.parameters(), lr=cfg.actor_lr, eps=cfg.ac_eps
        )
        self.critic_optim = torch.optim.Adam(
            self.critic.parameters(), lr=cfg.critic_lr, eps=cfg.ac_eps
        )
        self.two_hot = TwoHot(cfg.num_bins, cfg.vmin, cfg.vmax, self.device)
        self.retnorm = ReturnNormalizer(
            cfg.retnorm_decay, cfg.retnorm_low, cfg.retnorm_high, cfg.retnorm_limit, self.device
        )
        self.rescaler = ActionRescaler(env.action_space)
        self.buffer = EpisodeReplayBuffer(cfg.buffer_size, obs_dim, action_dim)
        self.updates_per_step = cfg.train_ratio / (cfg.batch_size * cfg.seq_len)
        self.seed = cfg.seed
        self._init_loop()
        self._update_credit = 0.0  # fractional updates owed by the train_ratio rule
        self._state: tuple[torch.Tensor, ...] | None = None  # (h, z, a) of `act`
        self._train_state: tuple[torch.Tensor, ...] | None = None  # same, of `learn`

    # --- helpers --------------------------------------------------------------------------------
    def _autocast(self) -> contextlib.AbstractContextManager:
        if not self.cfg.bf16:
            return contextlib.nullcontext()
        return torch.autocast(self.device.type, dtype=torch.bfloat16)

    def _tensors(self, batch: SequenceBatch) -> dict[str, torch.Tensor]:
        return {
            name: torch.from_numpy(getattr(batch, name)).to(self.device, non_blocking=True)
            for name in ("obs", "prev_action", "reward", "terminal", "mask", "has_prev")
        }

    # --- acting ---------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the recurrent state: the next `act` starts a new episode."""
        self._state = None

    @torch.no_grad()
    def _policy(
        self, obs: np.ndarray, state: tuple[torch.Tensor, ...] | None, deterministic: bool
    ) -> tuple[np.ndarray, tuple[torch.Tensor, ...]]:
        """Filter one observation into the recurrent state (h, z, last action) and act on it."""
        x = torch.as_tensor(check_observation(obs, self.obs_dim), device=self.device)
        m = self.model
        with self._autocast():
            if state is None:
                h, z = m.rssm.initial_state(1)
                a = torch.zeros(1, self.action_dim, device=self.device)
            else:
                h, z, a = state
            h = m.rssm.img_step(h, z, a)
            z = m.rssm.sample(m.rssm.posterior(h, m.encode(x.unsqueeze(0))), deterministic)
            mean, std = self.actor(feature(h, z))
            action = mean if deterministic else mean + std * torch.randn_like(std)
            action = action.clamp(-1.0, 1.0)  # what the env executes is what the model sees
        return action[0].float().cpu().numpy(), (h, z, action)

    def act_normalized(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """An action in [-1, 1]^A; advances the recurrent state by one observation (`reset()`
        starts a new episode). Training keeps its own state, so evaluating inside a `learn()`
        callback does not disturb the episode being collected."""
        action, self._state = self._policy(obs, self._state, deterministic)
        return action

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return self.rescaler.to_env(self.act_normalized(obs, deterministic))

    # --- learning -------------------------------------------------------------------------------
    def _world_model_loss(
        self, data: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """Total loss rec + rew + con + 0.5 dyn + 0.1 rep (masked means over valid steps), the
        posterior states (h, z) of every step, and the terms. Inputs are (T, B, ·)."""
        cfg, m = self.cfg, self.model
        mask, has_prev = data["mask"], data["has_prev"]
        embed = m.encode(data["obs"])
        h, z, post, prior = m.rssm.observe(embed, data["prev_action"])
        feat = feature(h, z)
        dyn, rep, kl = kl_losses(post, prior, cfg.free_nats)
        rec = (m.decoder(feat).float() - symlog(data["obs"])).pow(2).sum(-1)
        reward = soft_ce(m.reward(feat).float(), self.two_hot.encode(data["reward"]))
        cont = F.binary_cross_entropy_with_logits(
            m.cont(feat).float().squeeze(-1), 1.0 - data["terminal"], reduction="none"
        )
        steps, known = mask.sum().clamp(min=1.0), has_prev.sum().clamp(min=1.0)
        terms = {
            "rec": (rec * mask).sum() / steps,
            "dyn": (dyn * mask).sum() / steps,
            "rep": (rep * mask).sum() / steps,
            "kl": (kl * mask).sum() / steps,
            "reward": (reward * has_prev).sum() / known,
            "cont": (cont * has_prev).sum() / known,
        }
        total = (
            cfg.rec_scale * terms["rec"]
            + cfg.reward_scale * terms["reward"]
            + cfg.cont_scale * terms["cont"]
            + cfg.dyn_scale * terms["dyn"]
            + cfg.rep_scale * terms["rep"]
        )
        return total, h, z, terms

    def _imagine(self, h: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Roll the actor through the prior for `imag_horizon` steps from (h, z) (N starts):
        features (H+1, N, F) and policy entropies (H, N), differentiable w.r.t. the actor.

        The actor sees each state stop-gradient, as V1's `policy = actor(sg(s))` does: returns
        reach its parameters through each action and the dynamics it drives, not back through
        its own inputs (nor the entropy through the states before)."""
        rssm = self.model.rssm
        feats, entropies = [feature(h, z)], []
        for _ in range(self.cfg.imag_horizon):
            mean, std = self.actor(feats[-1].detach())
            action = mean + std * torch.randn_like(std)  # reparameterised: backprop
            h = rssm.img_step(h, z, action)
            z = rssm.sample(rssm.prior(h))
            feats.append(feature(h, z))
            entropies.append(normal_entropy(std))
        return torch.stack(feats), torch.stack(entropies)

    def _behavior_losses(
        self, h: torch.Tensor, z: torch.Tensor, terminal: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """Actor and critic losses from imagined rollouts of the detached starts (h, z)."""
        cfg, m = self.cfg, self.model
        feats, entropy = self._imagine(h, z)
        reward = self.two_hot.decode(m.reward(feats[1:]))  # r_{t+1}, (H, N)
        cont = (m.cont(feats[1:]).float().squeeze(-1) > 0).float()  # Bernoulli mode (V1)
        cont = torch.cat([1.0 - terminal.unsqueeze(0), cont])  # (H+1, N)
        value = self.two_hot.decode(self.critic(feats))  # (H+1, N), grads into the states
        ret = lambda_return(reward, value, cfg.discount * cont[1:], cfg.return_lambda)
        weight = (torch.cumprod(cfg.discount * cont, 0) / cfg.discount).detach()[:-1]
        scale = self.retnorm.update(ret)
        adv = (ret - value[:-1]) / scale
        actor_loss = -(weight * (adv + cfg.entropy_coef * entropy)).mean()
        critic_feats = feats[:-1].detach()
        logits = self.critic(critic_feats).float()
        with torch.no_grad():
            slow = self.two_hot.decode(self.slow_critic(critic_feats))
        critic_ce = soft_ce(logits, self.two_hot.encode(ret.detach()))
        slow_ce = soft_ce(logits, self.two_hot.encode(slow))
        critic_loss = (weight * (critic_ce + cfg.slowreg * slow_ce)).mean()
        terms = {
            "imag_return": ret.detach().mean(),
            "imag_reward": reward.detach().mean(),
            "return_scale": scale,
            "entropy": entropy.detach().mean(),
            "value": value.detach().mean(),
        }
        return actor_loss, critic_loss, terms

    def _starts(
        self, h: torch.Tensor, z: torch.Tensor, data: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Up to `imag_starts` valid posterior states, detached, and whether each is terminal."""
        valid = data["mask"].flatten().nonzero().squeeze(-1)
        if valid.numel() > self.cfg.imag_starts:
            pick = torch.randperm(valid.numel(), device=self.device)[: self.cfg.imag_starts]
            valid = valid[pick]
        return (
            h.flatten(0, 1)[valid].detach(),
            z.flatten(0, 1)[valid].detach(),
            data["terminal"].flatten()[valid],
        )

    def update(self) -> dict[str, float]:
        """One world-model step, then one actor and one critic step on imagined rollouts."""
        cfg = self.cfg
        data = self._tensors(self.buffer.sample_sequences(cfg.batch_size, cfg.seq_len, self.rng))
        with self._autocast():
            wm_loss, h, z, wm_terms = self._world_model_loss(data)
        self.model_optim.zero_grad(set_to_none=True)
        wm_loss.backward()
        model_norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.model_grad_clip)
        self.model_optim.step()

        with self._autocast():
            actor_loss, critic_loss, ac_terms = self._behavior_losses(*self._starts(h, z, data))
        actor_params = list(self.actor.parameters())
        self.actor_optim.zero_grad(set_to_none=True)
        actor_loss.backward(inputs=actor_params)  # world model and critic stay untouched
        actor_norm = torch.nn.utils.clip_grad_norm_(actor_params, cfg.actor_grad_clip)
        self.actor_optim.step()
        self.critic_optim.zero_grad(set_to_none=True)
        critic_loss.backward()
        critic_norm = torch.nn.utils.clip_grad_norm_(self.critic.parameters(), cfg.critic_grad_clip)
        self.critic_optim.step()
        with torch.no_grad():
            torch._foreach_lerp_(
                list(self.slow_critic.parameters()),
                list(self.critic.parameters()),
                cfg.slow_critic_fraction,
            )
        self.num_updates += 1
        return {
            "model_loss": float(wm_loss.detach()),
            "actor_loss": float(actor_loss.detach()),
            "critic_loss": float(critic_loss.detach()),
            "model_grad_norm": float(model_norm),
            "actor_grad_norm": float(actor_norm),
            "critic_grad_norm": float(critic_norm),
            **{k: float(v.detach()) for k, v in {**wm_terms, **ac_terms}.items()},
        }

    def _updates_due(self) -> int:
        """Updates owed after this env step: none in the prefill, `pretrain_updates` extra when
        it ends, then train_ratio / (B·T) per step, carried fractionally between steps."""
        cfg = self.cfg
        if self.num_timesteps < cfg.prefill_steps:
            return 0
        self._update_credit += self.updates_per_step
        due = int(self._update_credit)
        self._update_credit -= due
        if self.num_timesteps == cfg.prefill_steps:
            due += cfg.pretrain_updates
        return due

    def _on_episode_start(self, obs: np.ndarray) -> None:
        self._train_state = None

    def _collect_action(self, obs: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Uniform random actions in the prefill, then the actor's samples."""
        if self.num_timesteps < self.cfg.prefill_steps:
            return self.rng.uniform(-1.0, 1.0, self.action_dim).astype(np.float32), {}
        action, self._train_state = self._policy(obs, self._train_state, deterministic=False)
        return action, {}

    # --- checkpoints ----------------------------------------------------------------------------
    def save(self, path: str | Path, include_buffer: bool = True) -> Path:
        """Weights, slow critic, optimizers, return normaliser, counters and (optionally) the
        buffer: `learn()` on the loaded agent continues the run."""
        tensors: dict[str, Any] = {}
        for name in ("model", "actor", "critic", "slow_critic"):
            tensors.update({f"{name}/{k}": v for k, v in getattr(self, name).state_dict().items()})
        meta_optim = {}
        for name in ("model_optim", "actor_optim", "critic_optim"):
            opt_t, meta_optim[name] = optimizer_state(name, getattr(self, name))
            tensors.update(opt_t)
        tensors["retnorm/low"], tensors["retnorm/high"] = self.retnorm.low, self.retnorm.high
        common, meta = self._replay_state(include_buffer)
        tensors.update(common)
        meta.update(update_credit=self._update_credit, **meta_optim)
        return save_checkpoint(path, tensors, meta)

    @classmethod
    def load(cls, path: str | Path, env: gym.Env, **runtime: Any) -> DreamerV3:
        """Rebuild from `save()`; `runtime` may change device/bf16/threads only."""
        tensors, meta = read_agent_checkpoint(path, KIND, env, runtime, RUNTIME_KEYS, ("config",))
        agent = cls(env, from_dict(DreamerConfig, {**meta["config"], **runtime}))
        with restoring(path):
            agent._restore(tensors, meta)
        return agent

    def _restore(self, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
        for name in ("model", "actor", "critic", "slow_critic"):
            lead = name + "/"
            getattr(self, name).load_state_dict(
                {k[len(lead) :]: v for k, v in tensors.items() if k.startswith(lead)}
            )
        for name in ("model_optim", "actor_optim", "critic_optim"):
            load_optimizer_state(name, getattr(self, name), tensors, meta[name])
        self.retnorm.low.copy_(tensors["retnorm/low"].to(self.device))
        self.retnorm.high.copy_(tensors["retnorm/high"].to(self.device))
        self._restore_replay_state(tensors, meta)
        self._update_credit = float(meta["update_credit"])
        self._state = self._train_state = None

    def __repr__(self) -> str:
        params = sum(
            p.numel() for m in (self.model, self.actor, self.critic) for p in m.parameters()
        )
        cfg = self.cfg
        return (
            f"DreamerV3({cfg.preset}: {params / 1e6:.2f}M params, deter={cfg.deter}, "
            f"latents={cfg.stoch}x{cfg.classes}, train_ratio={cfg.train_ratio:g}, "
            f"device={self.device}, steps={self.num_timesteps})"
        )
