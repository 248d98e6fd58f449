"""The Planner protocol every semantic backend follows, and the helpers they share.

A planner turns an instruction into the paper's expert weights w (`weights`) and, for composite
instructions, into a Plan of steps (`plan`). Backends differ in how they score experts; they all
turn scores into weights with the same softmax, w_i = exp(s_i/τ) / Σ_j exp(s_j/τ), τ = 0.3.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from hwm_agents.semantic.cards import ExpertCard, check_cards
from hwm_agents.semantic.plan import Plan

TAU = 0.3
"""The paper's planner temperature (§4.1)."""

MAX_INSTRUCTION_CHARS = 2000


class PlannerFallbackWarning(UserWarning):
    """A planner could not use its backend and answered with its fallback instead."""


@runtime_checkable
class Planner(Protocol):
    """Maps an instruction to weights over experts and to a plan of steps."""

    name: str

    def weights(self, instruction: str, cards: Sequence[ExpertCard]) -> dict[str, float]:
        """A distribution over `cards` (keys in card order, >= 0, sums to 1)."""
        ...

    def plan(
        self,
        instruction: str,
        cards: Sequence[ExpertCard],
        targets: Collection[str] = (),
        predicates: Collection[str] = (),
        *,
        image: Any = None,
        stall: Stall | None = None,
    ) -> Plan:
        """An ordered plan whose names all come from `cards`, `targets` and `predicates`.

        `stall`: asked again because the previous plan stalled (see `Stall`); a planner may
        answer another plan, or the same one. Planners without this parameter still work:
        `replan` leaves it out for them."""
        ...


@dataclass(frozen=True)
class Stall:
    """The closed-loop feedback of a replan: `plan` made no progress at step `step` (its
    `until` predicate did not hold within the stall limit); `predicates` hold now."""

    plan: Plan
    step: int
    predicates: Mapping[str, bool]

    def to_dict(self) -> dict[str, Any]:
        """What a planner's prompt can carry: the plan's steps, the stalled one, the state."""
        return {
            "plan": [step.to_dict() for step in self.plan.steps],
            "stalled_step": self.step,
            "predicates_now": {name: bool(value) for name, value in self.predicates.items()},
        }


def check_stall(stall: Stall | None) -> Stall | None:
    if stall is not None and not isinstance(stall, Stall):
        raise TypeError(f"stall must be a Stall or None, got {type(stall).__name__}")
    return stall


def replan(
    planner: Planner,
    instruction: str,
    cards: Sequence[ExpertCard],
    targets: Collection[str],
    predicates: Collection[str],
    stall: Stall,
) -> Plan:
    """Ask `planner` again after `stall`, telling it what stalled where its `plan` accepts a
    `stall` argument (a planner written before it existed is asked as at the episode start)."""
    try:
        accepts = "stall" in inspect.signature(planner.plan).parameters
    except (TypeError, ValueError):  # a builtin or C callable: no signature to read
        accepts = False
    extra = {"stall": stall} if accepts else {}
    return planner.plan(instruction, cards, targets=targets, predicates=predicates, **extra)


def check_temperature(temperature: float) -> float:
    if isinstance(temperature, bool) or not isinstance(temperature, (int, float)):
        raise TypeError(f"temperature must be a number, got {temperature!r}")
    if not math.isfinite(temperature) or temperature <= 0:
        raise ValueError(f"temperature must be finite and > 0 (paper: 0.3), got {temperature}")
    return float(temperature)


def softmax_weights(
    names: Sequence[str], scores: Sequence[float], temperature: float = TAU
) -> dict[str, float]:
    """softmax(scores / temperature) as {name: weight}, computed stably in float64."""
    if not names:
        raise ValueError("need at least one name to weigh")
    s = np.asarray(scores, dtype=np.float64) / check_temperature(temperature)
    if s.shape != (len(names),) or not np.all(np.isfinite(s)):
        raise ValueError(f"need one finite score per name, got {list(scores)} for {list(names)}")
    e = np.exp(s - s.max())
    w = e / e.sum()
    return {name: float(x) for name, x in zip(names, w, strict=True)}


def uniform_weights(names: Sequence[str]) -> dict[str, float]:
    return {name: 1.0 / len(names) for name in names}


def check_instruction(instruction: str) -> str:
    """The instruction stripped; rejects non-strings, empty and oversized text."""
    if not isinstance(instruction, str):
        raise TypeError(f"instruction must be a string, got {type(instruction).__name__}")
    text = " ".join(instruction.split())
    if not text:
        raise ValueError("instruction is empty; say what the robot should do")
    if len(text) > MAX_INSTRUCTION_CHARS:
        raise ValueError(
            f"instruction has {len(text)} characters; at most {MAX_INSTRUCTION_CHARS} are planned"
        )
    return text


def check_names(names: Collection[str] | Mapping[str, Any], what: str) -> tuple[str, ...]:
    """Target or predicate names as a tuple; a mapping (env.targets()) gives its keys."""
    if isinstance(names, (str, bytes)) or not isinstance(names, Collection):
        raise TypeError(f"{what} must be a collection of names, got {type(names).__name__}")
    out = tuple(names)
    for name in out:
        if not isinstance(name, str) or not name:
            raise ValueError(f"{what} holds {name!r}; names must be non-empty strings")
    if len(set(out)) != len(out):
        raise ValueError(f"{what} holds duplicates: {list(out)}")
    return out


def check_plan_inputs(
    instruction: str,
    cards: Sequence[ExpertCard],
    targets: Collection[str] | Mapping[str, Any],
    predicates: Collection[str] | Mapping[str, Any],
) -> tuple[str, tuple[ExpertCard, ...], tuple[str, ...], tuple[str, ...]]:
    """What every `Planner.plan` validates first: the instruction, cards, target and predicate
    names (a mapping such as `env.targets()` gives its keys)."""
    return (
        check_instruction(instruction),
        tuple(check_cards(cards)),
        check_names(targets, "targets"),
        check_names(predicates, "predicates"),
    )


BACKENDS = ("embedding", "http", "uniform")


def make_planner(backend: str = "embedding", **kwargs: Any) -> Planner:
    """Build a planner by backend name; kwargs go to its constructor."""
    if backend == "embedding":
        from hwm_agents.semantic.embedding import EmbeddingPlanner

        return EmbeddingPlanner(**kwargs)
    if backend == "http":
        from hwm_agents.semantic.http_chat import HTTPChatPlanner

        return HTTPChatPlanner(**kwargs)
    if backend == "uniform":
        from hwm_agents.semantic.uniform import UniformPlanner

        return UniformPlanner(**kwargs)
    raise ValueError(f"unknown planner backend {backend!r}; choose one of {list(BACKENDS)}")
