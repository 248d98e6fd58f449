"""The semantic plan alone: the frozen experts composed by the planner's weights, no learning.

The paper writes the semantic layer's output as π_sem(T) = Σ_i w_i π_exp^i (§3.1): each plan
step's weights mix the experts' actions. `PlanPolicy` acts with exactly that: the MetaWorld
agent's planner, experts, plan stepping and replanning, with α = 1 (no gate) and without
TD-MPC2. It is what composition gives before any environment step is learned from, so it is the
reference a guided agent should beat (the leaderboard's "plan alone" column):

    policy = PlanPolicy(gym.make("HWM-Door-v0"))
    result = policy.evaluate(episodes=10, seed=1_000_000)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch

from hwm_agents.common.agent import ActionRescaler, check_observation
from hwm_agents.common.evaluation import EvalResult, run_episodes
from hwm_agents.experts.policy import ExpertPolicy
from hwm_agents.hierarchical.config import MetaWorldConfig
from hwm_agents.hierarchical.fusion import fused_action
from hwm_agents.hierarchical.guide import (
    ExpertGuide,
    asking_again,
    build_planner,
    check_hwm_env,
    select_experts,
)
from hwm_agents.semantic.base import Planner


class PlanPolicy:
    """a = Σ_i w_i π_i(s) on one HWM env, w from the current plan step (`PlanRunner`).

    `config` supplies what the MetaWorld agent would plan with (planner, instruction, experts,
    replan, stall_steps, fusion); its TD-MPC2 and gate keys are unused. `library` and `planner`
    as for `MetaWorldAgent`.
    """

    def __init__(
        self,
        env: gym.Env,
        config: MetaWorldConfig | None = None,
        *,
        library: dict[str, ExpertPolicy] | None = None,
        planner: Planner | None = None,
    ) -> None:
        base = check_hwm_env(env)
        cfg = config if config is not None else MetaWorldConfig()
        if not isinstance(cfg, MetaWorldConfig):
            raise TypeError(f"config must be a MetaWorldConfig, got {type(cfg).__name__}")
        self.env, self.cfg = env, cfg
        self.experts, self.cards = select_experts(env, cfg, library)
        self.expert_names = tuple(e.name for e in self.experts)
        self.planner = planner if planner is not None else build_planner(cfg)
        instruction = cfg.instruction or base.instruction
        self.plan = self.planner.plan(
            instruction,
            self.cards,
            targets=base.targets(),
            predicates=base.predicates(),
        )
        self.rescaler = ActionRescaler(env.action_space)
        self.guide = ExpertGuide(
            env,
            self.experts,
            self.cards,
            self.plan,
            to_agent=self.rescaler.from_env,
            replan=asking_again(self.planner, instruction, self.cards, env) if cfg.replan else None,
            stall_steps=cfg.stall_steps,
            distributions=cfg.fusion == "precision",
        )

    def reset(self) -> None:
        """A new episode: the plan starts over."""
        self.guide.reset()

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """The plan step's weighted expert action, in the env's action units."""
        obs = check_observation(obs, self.env.observation_space.shape[0])
        w, actions, stds = self.guide.step(obs)
        return self.rescaler.to_env(fused_action(torch.from_numpy(w), actions, stds))

    def evaluate(self, episodes: int = 10, seed: int = 0) -> EvalResult:
        """Seeded episodes on the env the policy was built for (its predicates drive the plan)."""
        return run_episodes(self.env, self.act, episodes, seed, reset=self.reset)

    def describe(self) -> dict[str, Any]:
        """What produced the actions: the plan (instruction, steps, weights) and the experts."""
        return {
            "plan": self.plan.to_dict(),
            "steps": " → ".join(self.plan.experts),
            "experts": list(self.expert_names),
            "fusion": self.cfg.fusion,
        }
