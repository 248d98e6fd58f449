"""The MetaWorld agent and its skill-transfer layer: fusion, the state-aware gate, plan runner.

    from hwm_agents.hierarchical import MetaWorldAgent
    agent = MetaWorldAgent(gym.make("HWM-Door-v0"), model_size="1M", planning="cpu")
    agent.learn(50_000)

The parts, usable alone:

    from hwm_agents.hierarchical import PlanPolicy, PlanRunner, StateGate, GateTrainer, fuse_actions
    PlanPolicy(env).evaluate(episodes=10)       # the experts composed by the plan, no learning
    runner = PlanRunner.for_env(plan, env, library_cards())
    step = runner.update(env.unwrapped.predicates())
    a_ref = fuse_actions(runner.weight_vector(), gate_p, expert_actions, alpha=0.7)

`PlanPolicy` is the semantic plan alone, Σ_i w_i π_i(s) (no gate, no TD-MPC2): the reference
the guided agent should beat.
`fusion` is w̃ = α·w + (1−α)·p and a_ref = Σ_i w̃_i a_i (and a precision-weighted alternative);
`gate` is p(i|s) = softmax(φ(s)ᵀψ_i), trained to maximize the critic's Q at a_ref; `plan_runner`
steps a semantic Plan on the env's predicates and replans when a step stalls.
"""

from hwm_agents.hierarchical.agent import MetaWorldAgent, Reference
from hwm_agents.hierarchical.composition import PlanPolicy
from hwm_agents.hierarchical.config import GUIDANCE_COEF, MetaWorldConfig
from hwm_agents.hierarchical.fusion import (
    ALPHA,
    fuse_actions,
    fuse_weights,
    precision_fusion,
    reference_action,
)
from hwm_agents.hierarchical.gate import ENTROPY_COEF, GateTrainer, StateGate, gate_loss
from hwm_agents.hierarchical.plan_runner import STALL_STEPS, PlanRunner, ReplanFn

__all__ = [
    "ALPHA",
    "ENTROPY_COEF",
    "GUIDANCE_COEF",
    "STALL_STEPS",
    "GateTrainer",
    "MetaWorldAgent",
    "MetaWorldConfig",
    "PlanPolicy",
    "PlanRunner",
    "Reference",
    "ReplanFn",
    "StateGate",
    "fuse_actions",
    "fuse_weights",
    "gate_loss",
    "precision_fusion",
    "reference_action",
]
