"""MetaWorld hyperparameters: TD-MPC2's plus the skill-transfer layer's, paper defaults.

The paper (§4.1) trains with τ = 0.3, λ = 0.05, H = 3, γ = 0.99, lr 1e-3, batch 256, α = 0.7;
those are the defaults here where TD-MPC2's differ (lr 3e-4, γ from the episode length). The
ablations of §4.3 are config values: `planner="uniform"` (no semantic planning), `alpha=1.0`
(no state-aware gate), `guidance_coef=0.0` (no expert guidance of the policy prior), and
`mppi_guidance=False` / `seed_guidance=False` for the other two uses of the fused experts.
`mpc_ref_coef` > 0 adds a fourth: a_ref's distance in MPPI's objective, `mpc_ref_radius` a hard
trust region around a_ref, `critic_target="reference"` a critic of the experts instead of π,
and `gate_prior="plan"` starts the gate at the plan's weights instead
of uniform (all off by default: not the paper's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from hwm_agents.common.config import check_numbers
from hwm_agents.hierarchical.fusion import ALPHA
from hwm_agents.hierarchical.gate import ENTROPY_COEF
from hwm_agents.hierarchical.plan_runner import STALL_STEPS
from hwm_agents.semantic.base import TAU
from hwm_agents.tdmpc2.config import TDMPC2Config

GUIDANCE_COEF = 0.05
"""The paper's λ: weight of ‖π(z_t) − a_ref,t‖² in the policy-prior loss."""


@dataclass(frozen=True)
class MetaWorldConfig(TDMPC2Config):
    # TD-MPC2 fields the paper sets differently
    lr: float = 1e-3
    discount: float | None = 0.99
    # semantic layer
    planner: Literal["embedding", "uniform", "http"] = "embedding"
    planner_temperature: float = TAU
    planner_base_url: str | None = None  # http backend: OpenAI-compatible API root
    planner_model: str | None = None  # http backend: served model name
    instruction: str | None = None  # None: the env's own instruction
    experts: tuple[str, ...] | None = None  # None: every trained expert that can run here
    replan: bool = True  # ask the planner again when a plan step stalls
    stall_steps: int = STALL_STEPS
    # state-aware gate and fusion
    alpha: float = ALPHA
    fusion: Literal["linear", "precision"] = "linear"
    gate_input: Literal["latent", "obs"] = "latent"
    gate_hidden: tuple[int, ...] = (256,)
    gate_embed_dim: int = 64
    gate_lr: float = 1e-3
    # c of the gate's pull toward its prior, c·KL(p ‖ prior): with the uniform prior the
    # paper's entropy bonus; with the plan prior a cost for moving weight off the plan
    gate_entropy_coef: float = ENTROPY_COEF
    # "plan" (not the paper's): p(i|s) ∝ w_i·exp(φ(s)ᵀψ_i), an untrained gate then keeps a_ref
    # at the plan alone instead of spreading (1−α) over every expert (`gate.StateGate`)
    gate_prior: Literal["uniform", "plan"] = "uniform"
    # physical layer: how a_ref guides TD-MPC2
    guidance_coef: float = GUIDANCE_COEF
    mppi_guidance: bool = True
    expert_trajs: int = 8  # MPPI candidates from the fused experts (the first exactly a_ref)
    expert_traj_std: float = 0.1  # noise on the other expert candidates
    # c of the MPC objective's −c·mean_t ‖a_t − a_ref‖² (the paper's "a_ref is incorporated into
    # the optimization objective", read as MPPI's); 0: off, the paper's λ then acts on π only
    mpc_ref_coef: float = 0.0
    # "value": c is in units of the candidates' mean |value| (per planning iteration), as TD3+BC
    # divides its Q term by mean |Q| (Fujimoto & Gu 2021): the pull keeps its weight against the
    # value as returns grow, and does not depend on the reward's scale
    mpc_ref_scale: Literal["absolute", "value"] = "absolute"
    # r of a trust region around a_ref: MPPI samples, scores and acts only in
    # {a : ‖a_t − a_ref‖ ≤ r} (each candidate moved radially onto it), so the critic is never asked
    # about, nor the env given, actions far from the experts' data; None: off
    mpc_ref_radius: float | None = None
    # what the critic evaluates: "policy" (TD-MPC2's: the TD target and MPPI's terminal value
    # take π's action) or "reference" (both take a_ref: Q values following the experts; see
    # the agent's module docstring)
    critic_target: Literal["policy", "reference"] = "policy"
    seed_guidance: bool = True
    # std of the noise on a_ref in the seed phase. Small, because the experts act in a narrow band
    # (stand: 0.3 of the joint range): held 300 steps on HWM-Stand, a_ref + N(0, σ²) stays up
    # 107 steps at σ = 0.05, 75 at 0.1, 58 at 0.3 (133 with no noise; seed 0-2, untrained gate).
    seed_noise: float = 0.05
    step_log_every: int = 10  # steps between rows of steps.csv (w, p, w̃, plan step); 0: off

    def __post_init__(self) -> None:
        super().__post_init__()
        check_numbers(
            self,
            positive=("planner_temperature", "gate_lr"),
            nonnegative=(
                "guidance_coef",
                "gate_entropy_coef",
                "expert_traj_std",
                "seed_noise",
                "mpc_ref_coef",
            ),
        )
        radius = self.mpc_ref_radius
        if radius is not None and not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"mpc_ref_radius must be > 0 (or None: off), got {radius}")
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha must lie in [0, 1] (1 disables the gate), got {self.alpha}")
        for key in ("stall_steps", "gate_embed_dim"):
            if getattr(self, key) < 1:
                raise ValueError(f"{key} must be >= 1, got {getattr(self, key)}")
        for key in ("expert_trajs", "step_log_every"):
            if getattr(self, key) < 0:
                raise ValueError(f"{key} must be >= 0, got {getattr(self, key)}")
        if any(h < 1 for h in self.gate_hidden):
            raise ValueError(f"gate_hidden widths must be >= 1, got {self.gate_hidden}")
        if self.experts is not None and not self.experts:
            raise ValueError("experts must name at least one expert (or be None for all)")
        if self.planner == "http" and not (self.planner_base_url and self.planner_model):
            raise ValueError("planner='http' needs planner_base_url and planner_model")

    @property
    def gate_enabled(self) -> bool:
        return self.alpha < 1.0
