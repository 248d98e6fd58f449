"""The MetaWorld agent: semantic expert weights, a state-aware gate, fusion, guided TD-MPC2.

Per episode the planner maps the env's instruction to a plan (steps of expert weights w, target
bindings and completion predicates; `hwm_agents.semantic`). Per step:

1. the plan runner advances on the env's predicates and replans a stalled step (`PlanRunner`);
   the frozen experts act on their observation parts, target slots bound (`ExpertGuide`);
2. the gate gives p(i|s) = softmax(φ(s)ᵀψ_i) over the TD-MPC2 latent (or the observation);
3. w̃ = α·w + (1−α)·p and a_ref = Σ_i w̃_i π_i(s) (or the precision-weighted product of the
   experts' Gaussians, `fusion="precision"`);
4. TD-MPC2 acts, guided by a_ref three ways: the policy-prior loss gains λ·‖π(z_t) − a_ref,t‖²
   (a_ref stored with each transition), MPPI weighs `expert_trajs` fused-expert sequences
   (a_ref held over the horizon, exactly and with noise) beside π's and its Gaussian's, and the
   seed phase acts with a_ref plus noise instead of uniform random actions; with
   `mpc_ref_coef` = c > 0, MPPI's objective also pays c · mean_t ‖a_t − a_ref‖² (off by default;
   `mpc_ref_scale="value"` multiplies c by the candidates' mean |value|); with `mpc_ref_radius`
   = r, MPPI samples and acts only within ‖a_t − a_ref‖ ≤ r (off by default); with
   `critic_target="reference"` the critic values following the experts, not π (below).

What the critic evaluates. TD-MPC2's TD target and MPPI's terminal value take π's action, so Q
is the value of acting once and then following π. Where the experts carry the agent and π
cannot yet (on HWM-Door π alone falls within 23-50 steps while a_ref opens the door), MPPI's
data lies near a_ref and π's actions far from it (0.5-0.8), so the TD target is the critic's
extrapolation at actions the buffer never holds: nothing ties its ranking of the actions near
a_ref to what they then do, and MPPI, maximizing it, leaves a_ref.
`critic_target="reference"` bootstraps from the a_ref stored with each next state instead and
values MPPI's horizon end at the current a_ref: Q becomes the value of following the experts,
and MPPI a rollout policy that improves on them where its model finds better (Bertsekas'
rollout with a base policy; the one-step improvement on a behaviour Q of Brandfonbrener et al.
2021). Off by default: not the paper's.

The gate trains after each TD-MPC2 update on the same batch: it maximizes the critic's Q at
the a_ref its p would have produced at the replayed states (`gate.gate_loss`: −Q/S +
c·KL(p ‖ prior), the paper's entropy bonus with its uniform prior, through the fusion the agent
acts with: with `fusion="precision"` the experts' stds are stored
with each transition too). Every mechanism has an off switch (`MetaWorldConfig`), for the
paper's ablations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from hwm_agents.common.agent import check_observation
from hwm_agents.common.checkpoint import CheckpointError, load_optimizer_state, optimizer_state
from hwm_agents.common.config import from_dict, to_dict
from hwm_agents.common.logging import CSVLogger
from hwm_agents.experts.policy import ExpertPolicy
from hwm_agents.hierarchical.config import MetaWorldConfig
from hwm_agents.hierarchical.fusion import fuse_weights, fused_action
from hwm_agents.hierarchical.gate import GateTrainer, StateGate
from hwm_agents.hierarchical.guide import (
    ExpertGuide,
    asking_again,
    build_planner,
    check_hwm_env,
    expert_digest,
    select_experts,
)
from hwm_agents.semantic.base import Planner
from hwm_agents.semantic.plan import Plan
from hwm_agents.tdmpc2.agent import TDMPC2

KIND = "metaworld"


@dataclass(frozen=True)
class Reference:
    """One step's fusion: plan weights w, gate p, fused w̃ (N,), expert actions (N, A), a_ref,
    and the experts' stds (N, A) when the fusion is precision-weighted."""

    w: np.ndarray
    p: np.ndarray
    w_tilde: np.ndarray
    actions: np.ndarray
    a_ref: np.ndarray
    stds: np.ndarray | None = None


class MetaWorldAgent(TDMPC2):
    """TD-MPC2 guided by a semantically weighted, state-gated fusion of frozen experts.

    `MetaWorldAgent(env, config, library=None, planner=None, **overrides)` on an HWM env.
    library: {name: ExpertPolicy} (default: the shipped library's trained experts that can run
        on `env`, or `config.experts`). planner: a `hwm_agents.semantic.Planner`, or a backend
        name ("embedding", "uniform", "http"; default: the config's).
    `act()` reads plan predicates from the env bound last: the training env, the one
    `evaluate()` ran, or `bind(env)`.
    """

    KIND = KIND
    CONFIG = MetaWorldConfig
    METRICS = (*TDMPC2.METRICS, "guidance", "gate_loss", "gate_q", "gate_entropy", "gate_p_max")
    EPISODE_STATS: ClassVar[tuple[str, ...]] = (
        "ref_distance",
        "plan_step",
        "plan_advances",
        "plan_stalls",
        "plan_replans",
    )

    def __init__(
        self,
        env: gym.Env,
        config: MetaWorldConfig | None = None,
        *,
        library: dict[str, ExpertPolicy] | None = None,
        planner: Planner | str | None = None,
        **overrides: Any,
    ) -> None:
        check_hwm_env(env)
        if isinstance(planner, str):  # a backend name is the config field of that name
            overrides["planner"], planner = planner, None
        config = config if config is not None else MetaWorldConfig()
        if not isinstance(config, MetaWorldConfig):
            raise TypeError(f"config must be a MetaWorldConfig, got {type(config).__name__}")
        if overrides:
            config = from_dict(MetaWorldConfig, {**to_dict(config), **overrides})
        self.experts, self.cards = select_experts(env, config, library)
        self.expert_names = tuple(e.name for e in self.experts)
        n, a = len(self.experts), int(np.prod(env.action_space.shape))
        extras = {"a_ref": a, "w": n, "expert_actions": n * a}
        if config.fusion == "precision":
            extras["expert_stds"] = n * a
        super().__init__(env, config, extras=extras)
        cfg = self.cfg
        self.planner = planner if planner is not None else build_planner(cfg)
        self._plans: dict[tuple, Plan] = {}
        self.gate, self.gate_trainer = self.new_gate()
        self._guide = self._make_guide(env)  # the training env's
        self._acting_guide: ExpertGuide | None = None
        self._reference: Reference | None = None  # the step's fusion, read by MPPI
        self._step_log: CSVLogger | None = None
        self._episode_sums: dict[str, float] = {}

    def new_gate(self) -> tuple[StateGate, GateTrainer]:
        """An untrained gate and its trainer, as the config says (the agent's own at init)."""
        cfg = self.cfg
        gate_dim = cfg.latent_dim if cfg.gate_input == "latent" else self.obs_dim
        gate = StateGate(
            gate_dim, len(self.experts), cfg.gate_hidden, cfg.gate_embed_dim, prior=cfg.gate_prior
        ).to(self.device)
        trainer = GateTrainer(
            gate, lr=cfg.gate_lr, alpha=cfg.alpha, entropy_coef=cfg.gate_entropy_coef
        )
        return gate, trainer

    # --- experts, plans, guides -----------------------------------------------------------------
    def plan_for(self, env: gym.Env) -> Plan:
        """The planner's plan for `env`'s instruction (or `config.instruction`), cached."""
        base = check_hwm_env(env)
        key = self._plan_key(env)
        if key not in self._plans:
            self._plans[key] = self.planner.plan(
                key[0], self.cards, targets=base.targets(), predicates=base.predicates()
            )
        return self._plans[key]

    def _plan_key(self, env: gym.Env) -> tuple:
        base = env.unwrapped
        return (
            self.cfg.instruction or base.instruction,
            tuple(base.targets()),
            tuple(base.predicates()),
        )

    def _make_guide(self, env: gym.Env) -> ExpertGuide:
        replan = None
        if self.cfg.replan:
            replan = asking_again(self.planner, self._plan_key(env)[0], self.cards, env)
        return ExpertGuide(
            env,
            self.experts,
            self.cards,
            self.plan_for(env),
            to_agent=self.rescaler.from_env,
            replan=replan,
            stall_steps=self.cfg.stall_steps,
            distributions=self.cfg.fusion == "precision",
        )

    def bind(self, env: gym.Env) -> None:
        """Make `act()` follow `env`'s predicates (the env it is acting in)."""
        if (
            int(np.prod(env.observation_space.shape)) != self.obs_dim
            or int(np.prod(env.action_space.shape)) != self.action_dim
        ):
            raise ValueError("env has other observation or action dimensions than the agent's")
        self._acting_guide = self._make_guide(env)

    # --- fusion ---------------------------------------------------------------------------------
    def _gate_input(self, obs: torch.Tensor) -> torch.Tensor:
        if self.cfg.gate_input == "obs":
            return obs
        with self._autocast():
            return self.model.encode(obs).float()

    @torch.no_grad()
    def fuse(self, guide: ExpertGuide, obs: np.ndarray) -> Reference:
        """One step of the skill-transfer layer on `guide`'s env: w, p, w̃ and a_ref."""
        w, actions, stds = guide.step(obs)
        n = len(self.experts)
        if self.cfg.gate_enabled:
            x = torch.as_tensor(np.asarray(obs, np.float32), device=self.device)
            w_t = torch.as_tensor(w, device=self.device)
            p = self.gate(self._gate_input(x.unsqueeze(0)), w_t)[0].float().cpu().numpy()
        else:
            p = np.full(n, 1.0 / n, np.float32)
        w_tilde = fuse_weights(
            torch.from_numpy(w), torch.from_numpy(p), self.cfg.alpha, check=False
        )
        return Reference(
            w,
            p,
            w_tilde.numpy().astype(np.float32),
            actions,
            fused_action(w_tilde, actions, stds),
            stds,
        )

    def _guide_candidates(self) -> torch.Tensor | None:
        """a_ref held over the horizon: once exactly, the rest with noise (MPPI candidates)."""
        cfg, ref = self.cfg, self._reference
        if ref is None or not cfg.mppi_guidance or cfg.expert_trajs == 0:
            return None
        a_ref = torch.as_tensor(ref.a_ref, device=self.device)
        seqs = a_ref.expand(cfg.horizon, cfg.expert_trajs, self.action_dim).clone()
        seqs[:, 1:] += cfg.expert_traj_std * self._randn(
            cfg.horizon, cfg.expert_trajs - 1, self.action_dim
        )
        return seqs.clamp_(-1, 1)

    def _plan_penalty(self, actions: torch.Tensor, value: torch.Tensor) -> torch.Tensor | None:
        """c · mean_t ‖a_t − a_ref‖² for each candidate sequence (H, n, A) → (n,); with
        `mpc_ref_scale="value"` times mean_n |value_n|, the candidates' own value scale."""
        coef, ref = self.cfg.mpc_ref_coef, self._reference
        if coef == 0 or ref is None:
            return None
        a_ref = torch.as_tensor(ref.a_ref, device=actions.device)
        if self.cfg.mpc_ref_scale == "value":
            coef = coef * value.abs().mean()
        return coef * (actions.float() - a_ref).pow(2).sum(-1).mean(0)

    def _terminal_action(self, z: torch.Tensor, pi_noise: torch.Tensor) -> torch.Tensor:
        """With `critic_target="reference"` the current a_ref, held (the experts' action at an
        imagined state cannot be known; the exact a_ref candidate holds it the same way)."""
        ref = self._reference
        if self.cfg.critic_target == "policy" or ref is None:
            return super()._terminal_action(z, pi_noise)
        a_ref = torch.as_tensor(ref.a_ref, device=z.device, dtype=z.dtype)
        return a_ref.expand(z.shape[0], -1)

    def _feasible(self, actions: torch.Tensor) -> torch.Tensor:
        """In the box, and with `mpc_ref_radius` = r within r of a_ref: a candidate farther away
        moves radially onto the ball's surface (the box and the ball are convex, a_ref lies in
        both, so the result stays in the box)."""
        actions = super()._feasible(actions)
        radius, ref = self.cfg.mpc_ref_radius, self._reference
        if radius is None or ref is None:
            return actions
        a_ref = torch.as_tensor(ref.a_ref, device=actions.device, dtype=actions.dtype)
        offset = actions - a_ref
        norm = offset.float().norm(dim=-1, keepdim=True)
        shrink = (radius / norm.clamp_min(1e-12)).clamp(max=1.0).to(actions.dtype)
        return a_ref + offset * shrink

    def _guided_action(self, obs: np.ndarray, ref: Reference, deterministic: bool) -> np.ndarray:
        self._reference = ref
        try:
            return self.act_normalized(obs, deterministic)
        finally:
            self._reference = None

    # --- acting ---------------------------------------------------------------------------------
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        if self._acting_guide is None:
            self._acting_guide = self._make_guide(self.env)
        obs = check_observation(obs, self.obs_dim)  # before the plan runner moves on it
        ref = self.fuse(self._acting_guide, obs)
        return self.rescaler.to_env(self._guided_action(obs, ref, deterministic))

    def reset(self) -> None:
        """A new episode for `act()`: MPPI's warm start and the acting plan start over."""
        super().reset()
        if self._acting_guide is not None:
            self._acting_guide.reset()

    def evaluate(
        self, env: gym.Env, episodes: int = 10, seed: int = 0, deterministic: bool = True
    ) -> Any:
        self.bind(env)
        return super().evaluate(env, episodes, seed, deterministic)

    # --- learning -------------------------------------------------------------------------------
    def learn(
        self,
        total_steps: int,
        callback: Any = None,
        log_dir: str | Path | None = None,
        progress: bool = False,
    ) -> MetaWorldAgent:
        """TD-MPC2's loop; with `log_dir`, `steps.csv` gets w, p, w̃ and the plan step every
        `step_log_every` steps."""
        every = self.cfg.step_log_every
        self._step_log = CSVLogger(Path(log_dir) / "steps.csv") if log_dir and every else None
        try:
            super().learn(total_steps, callback, log_dir, progress)
        finally:
            self._step_log = None
        return self

    def _on_episode_start(self, obs: np.ndarray) -> None:
        TDMPC2.reset(self)  # the training episode's warm start; the acting plan is not touched
        self._guide.reset()
        self._episode_sums = {"ref_distance": 0.0}

    def _collect_action(self, obs: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        cfg = self.cfg
        ref = self.fuse(self._guide, obs)
        if self.num_timesteps < cfg.seed_steps:
            if cfg.seed_guidance:
                noise = cfg.seed_noise * self.rng.standard_normal(self.action_dim)
                action = np.clip(ref.a_ref + noise, -1.0, 1.0).astype(np.float32)
            else:
                action = self._seed_action()
        else:
            action = self._guided_action(obs, ref, deterministic=False)
        distance = float(np.linalg.norm(action - ref.a_ref))
        self._episode_sums["ref_distance"] += distance
        if self._step_log is not None and self.num_timesteps % cfg.step_log_every == 0:
            self._step_log.log(self._step_row(ref, distance))
        extras = {"a_ref": ref.a_ref, "w": ref.w, "expert_actions": ref.actions.reshape(-1)}
        if ref.stds is not None:
            extras["expert_stds"] = ref.stds.reshape(-1)
        return action, extras

    def _step_row(self, ref: Reference, distance: float) -> dict[str, Any]:
        row: dict[str, Any] = {
            "step": self.num_timesteps,
            "plan_step": self._guide.runner.index,
            "ref_distance": distance,
        }
        for key, values in (("w", ref.w), ("p", ref.p), ("w_tilde", ref.w_tilde)):
            row.update(
                {
                    f"{key}_{name}": float(v)
                    for name, v in zip(self.expert_names, values, strict=True)
                }
            )
        return row

    def _episode_row(self, event: Any, wall_s: float) -> dict[str, Any]:
        log = self._guide.runner.log
        length = max(event.episode_length, 1)
        return {
            **super()._episode_row(event, wall_s),
            "ref_distance": self._episode_sums.get("ref_distance", math.nan) / length,
            "plan_step": log["plan_step"],
            "plan_advances": log["advances"],
            "plan_stalls": log["stalls"],
            "plan_replans": log["replans"],
        }

    def _pi_loss(
        self, zs: torch.Tensor, members: torch.Tensor, a_ref: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """TD-MPC2's policy loss + λ · mean_t ρ^t mean_b ‖π(z_t) − a_ref,t‖² (π's mean action)."""
        loss, terms, mean = self._pi_objective(zs, members)
        if a_ref is None:
            return loss, terms
        distance = (mean[:-1].float() - a_ref).pow(2).sum(-1).mean(1)  # (H,)
        guidance = (distance * self.rho[:-1]).mean()
        return loss + self.cfg.guidance_coef * guidance, {**terms, "guidance": guidance}

    def _policy_loss_inputs(self, batch: Any) -> tuple[torch.Tensor, ...]:
        if self.cfg.guidance_coef == 0:
            return ()
        return (torch.from_numpy(batch.extras["a_ref"]).to(self.device),)

    def _bootstrap_actions(self, batch: Any) -> torch.Tensor | None:
        """With `critic_target="reference"` the a_ref stored with each next state (NaN at an
        episode's final one, where the TD target falls back to π's action)."""
        if self.cfg.critic_target == "policy":
            return None
        return torch.from_numpy(batch.next_extras["a_ref"]).to(self.device)

    def _after_update(self, batch: Any, zs: torch.Tensor) -> dict[str, float]:
        """One gate step on the batch's first states: maximize Q(z, a_ref(p)), held to the
        gate's prior."""
        if not self.cfg.gate_enabled:
            return {}
        n, a = len(self.experts), self.action_dim
        w = torch.from_numpy(batch.extras["w"][0]).to(self.device)
        actions = torch.from_numpy(batch.extras["expert_actions"][0]).to(self.device)
        z = zs[0].float()
        x = z if self.cfg.gate_input == "latent" else torch.from_numpy(batch.obs[0]).to(self.device)
        members = self._pair()

        def q_fn(_x: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
            return self._q(z, action, members, detach=True).mean(0)

        stds = batch.extras.get("expert_stds")
        if stds is not None:
            stds = torch.from_numpy(stds[0]).to(self.device).view(-1, n, a)
        terms = self.gate_trainer.step(x, w, actions.view(-1, n, a), q_fn, stds)
        return {
            "gate_loss": terms["loss"],
            "gate_q": terms["q"],
            "gate_entropy": terms["entropy"],
            "gate_p_max": terms["p_max"],
        }

    # --- checkpoints ----------------------------------------------------------------------------
    def _checkpoint_state(self, include_buffer: bool) -> tuple[dict[str, Any], dict[str, Any]]:
        tensors, meta = super()._checkpoint_state(include_buffer)
        tensors.update({f"gate/{k}": v for k, v in self.gate.state_dict().items()})
        gate_t, gate_meta = optimizer_state("gate_optim", self.gate_trainer.optimizer)
        tensors.update(gate_t)
        scale = self.gate_trainer.state_dict()["q_scale"]
        meta.update(
            gate_optim=gate_meta,
            gate_q_scale=scale,
            experts={e.name: expert_digest(e) for e in self.experts},
            plan=self._guide.runner.episode_plan.to_dict(),  # not an episode's replanned one
        )
        return tensors, meta

    @classmethod
    def _saved_config(cls, meta: dict[str, Any]) -> dict[str, Any]:
        return {**meta["config"], "experts": list(meta["experts"])}

    @classmethod
    def load(
        cls,
        path: str | Path,
        env: gym.Env,
        *,
        library: dict[str, ExpertPolicy] | None = None,
        planner: Planner | None = None,
        **runtime: Any,
    ) -> MetaWorldAgent:
        """Rebuild from `save()` with the same experts (checked by digest) and plan."""
        return cls._load(path, env, runtime, library=library, planner=planner)

    def _restore(self, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
        digests = {e.name: expert_digest(e) for e in self.experts}
        if digests != meta["experts"]:
            changed = sorted(k for k in meta["experts"] if digests.get(k) != meta["experts"][k])
            raise CheckpointError(
                f"experts {changed} differ from those this agent learned with "
                "(their weights changed since the checkpoint was written)"
            )
        super()._restore(tensors, meta)
        self.gate.load_state_dict(
            {k[len("gate/") :]: v for k, v in tensors.items() if k.startswith("gate/")}
        )
        load_optimizer_state("gate_optim", self.gate_trainer.optimizer, tensors, meta["gate_optim"])
        if self.gate_trainer.scale is not None and meta["gate_q_scale"] is not None:
            self.gate_trainer.scale.value.fill_(float(meta["gate_q_scale"]))
        plan = Plan.from_dict(meta["plan"])
        self._plans[self._plan_key(self.env)] = plan  # the plan it learned with, not a new one
        self._guide.reset(plan)

    def __repr__(self) -> str:
        return (
            f"MetaWorldAgent(experts={list(self.expert_names)}, planner="
            f"{getattr(self.planner, 'name', type(self.planner).__name__)}, "
            f"alpha={self.cfg.alpha}, lambda={self.cfg.guidance_coef}, "
            f"{super().__repr__()})"
        )
