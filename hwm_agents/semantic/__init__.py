"""The MetaWorld semantic layer: instruction -> weights over experts and a plan of steps.

    from hwm_agents.experts import library_cards
    from hwm_agents.semantic import EmbeddingPlanner
    plan = EmbeddingPlanner().plan("open the door and walk through it", library_cards(),
                                   targets=env.unwrapped.targets(),
                                   predicates=env.unwrapped.predicates())

Backends: EmbeddingPlanner (default, offline MiniLM), HTTPChatPlanner (OpenAI-compatible chat
endpoint, falls back to embeddings), UniformPlanner (the "no semantic planning" ablation).
Importing this package does not import torch; the encoder loads on first use.
"""

from hwm_agents.semantic.base import (
    TAU,
    Planner,
    PlannerFallbackWarning,
    Stall,
    make_planner,
    replan,
    softmax_weights,
)
from hwm_agents.semantic.cards import ExpertCard
from hwm_agents.semantic.embedding import EmbeddingPlanner
from hwm_agents.semantic.http_chat import HTTPChatPlanner
from hwm_agents.semantic.plan import Plan, PlanError, PlanStep
from hwm_agents.semantic.uniform import UniformPlanner
from hwm_agents.semantic.vocabulary import HWM_VOCABULARY, PredicateInfo, Vocabulary

__all__ = [
    "HWM_VOCABULARY",
    "TAU",
    "EmbeddingPlanner",
    "ExpertCard",
    "HTTPChatPlanner",
    "Plan",
    "PlanError",
    "PlanStep",
    "Planner",
    "PlannerFallbackWarning",
    "PredicateInfo",
    "Stall",
    "UniformPlanner",
    "Vocabulary",
    "make_planner",
    "replan",
    "softmax_weights",
]
