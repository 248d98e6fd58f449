"""Plan and PlanStep: what a planner hands the agent, checkable against the names it was given.

A plan is an ordered list of steps. Each step carries a distribution over experts, an optional
binding of an expert's target slot to an env target (`{"goal_rel": "door_handle"}`: feed the
reach expert the handle's position where it expects its goal) and the predicate that ends the
step (None: run until the episode ends). `Plan.weights` is the instruction-level distribution,
the paper's w. Plans round-trip through JSON so runs can save the plan they executed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from hwm_agents.semantic.cards import ExpertCard, check_cards

WEIGHT_SUM_TOLERANCE = 1e-6


class PlanError(ValueError):
    """A plan (or a planner's reply) names something it was not given or is malformed."""


def check_distribution(weights: Mapping[str, float], what: str = "weights") -> dict[str, float]:
    """A copy of `weights` after checking it is a distribution: finite, >= 0, sums to 1."""
    if not isinstance(weights, Mapping) or not weights:
        raise PlanError(f"{what} must be a non-empty mapping of expert name -> weight")
    out: dict[str, float] = {}
    for name, value in weights.items():
        if not isinstance(name, str) or not name:
            raise PlanError(f"{what} has a non-string key {name!r}")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise PlanError(f"{what}[{name!r}] = {value!r} is not a number")
        if not math.isfinite(value) or value < 0:
            raise PlanError(f"{what}[{name!r}] = {value!r}; weights must be finite and >= 0")
        out[name] = float(value)
    total = sum(out.values())
    if abs(total - 1.0) > WEIGHT_SUM_TOLERANCE:
        raise PlanError(f"{what} sum to {total:.8f}, not 1")
    return out


@dataclass(frozen=True)
class PlanStep:
    """One step: run the experts mixed by `weights` until predicate `until` holds."""

    weights: dict[str, float]
    until: str | None = None
    binding: dict[str, str] = field(default_factory=dict)
    clause: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "weights", check_distribution(self.weights, "step weights"))
        if self.until is not None and (not isinstance(self.until, str) or not self.until):
            raise PlanError(f"step 'until' must be a predicate name or None, got {self.until!r}")
        if not isinstance(self.binding, Mapping):
            raise PlanError(f"step binding must map slot -> target name, got {self.binding!r}")
        for slot, target in self.binding.items():
            if not (isinstance(slot, str) and slot and isinstance(target, str) and target):
                raise PlanError(f"step binding {slot!r}: {target!r} must map a slot to a target")
        object.__setattr__(self, "binding", dict(self.binding))
        if not isinstance(self.clause, str):
            raise PlanError(f"step clause must be a string, got {type(self.clause).__name__}")

    @property
    def expert(self) -> str:
        """The expert with the largest weight (the first listed among ties)."""
        return max(self.weights, key=self.weights.__getitem__)

    def to_dict(self) -> dict[str, Any]:
        return {
            "weights": dict(self.weights),
            "until": self.until,
            "binding": dict(self.binding),
            "clause": self.clause,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PlanStep:
        if not isinstance(data, Mapping):
            raise PlanError(f"a plan step must be an object, got {type(data).__name__}")
        unknown = sorted(set(data) - {"weights", "until", "binding", "clause"})
        if unknown:
            raise PlanError(f"plan step has unknown keys {unknown}")
        if "weights" not in data:
            raise PlanError("plan step lacks 'weights'")
        return cls(
            weights=data["weights"],
            until=data.get("until"),
            binding=data.get("binding") or {},
            clause=data.get("clause", ""),
        )


@dataclass(frozen=True)
class Plan:
    """A planner's answer for one instruction: w over experts and the ordered steps."""

    instruction: str
    weights: dict[str, float]
    steps: tuple[PlanStep, ...]
    backend: str
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.instruction, str):
            raise PlanError("plan instruction must be a string")
        object.__setattr__(self, "weights", check_distribution(self.weights, "plan weights"))
        steps = tuple(self.steps)
        if not steps or not all(isinstance(s, PlanStep) for s in steps):
            raise PlanError("a plan needs at least one PlanStep")
        object.__setattr__(self, "steps", steps)
        if not isinstance(self.backend, str) or not self.backend:
            raise PlanError("plan backend must be a non-empty string")
        if not isinstance(self.metadata, Mapping):
            raise PlanError("plan metadata must be a mapping")
        object.__setattr__(self, "metadata", dict(self.metadata))

    @property
    def experts(self) -> tuple[str, ...]:
        """Each step's top expert, in order."""
        return tuple(step.expert for step in self.steps)

    def validate(
        self,
        cards: Sequence[ExpertCard],
        targets: Collection[str] = (),
        predicates: Collection[str] = (),
    ) -> Plan:
        """Check every name against the cards, targets and predicates; returns self if valid.

        Weights must cover exactly the cards' names; a binding's slot must be the target slot of
        a card and its target one of `targets`; `until` must be one of `predicates` (or None).
        """
        cards = check_cards(cards)
        names = [card.name for card in cards]
        slots = {card.target_slot for card in cards if card.target_slot}
        targets, predicates = set(targets), set(predicates)
        for where, weights in [("plan", self.weights)] + [
            (f"step {i}", step.weights) for i, step in enumerate(self.steps)
        ]:
            if list(weights) != names:
                raise PlanError(f"{where} weights name {list(weights)}, expected exactly {names}")
        for i, step in enumerate(self.steps):
            if step.until is not None and step.until not in predicates:
                raise PlanError(
                    f"step {i} waits on unknown predicate {step.until!r}; "
                    f"known: {sorted(predicates)}"
                )
            for slot, target in step.binding.items():
                if slot not in slots:
                    raise PlanError(f"step {i} binds {slot!r}, not a target slot: {sorted(slots)}")
                if target not in targets:
                    raise PlanError(
                        f"step {i} binds {slot!r} to unknown target {target!r}; "
                        f"known: {sorted(targets)}"
                    )
        return self

    def to_dict(self) -> dict[str, Any]:
        return {
            "instruction": self.instruction,
            "backend": self.backend,
            "weights": dict(self.weights),
            "steps": [step.to_dict() for step in self.steps],
            "metadata": dict(self.metadata),
        }

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Plan:
        if not isinstance(data, Mapping):
            raise PlanError(f"a plan must be a JSON object, got {type(data).__name__}")
        missing = [k for k in ("instruction", "backend", "weights", "steps") if k not in data]
        if missing:
            raise PlanError(f"plan lacks keys {missing}")
        if not isinstance(data["steps"], list):
            raise PlanError("plan 'steps' must be a list")
        return cls(
            instruction=data["instruction"],
            weights=data["weights"],
            steps=tuple(PlanStep.from_dict(s) for s in data["steps"]),
            backend=data["backend"],
            metadata=data.get("metadata") or {},
        )

    @classmethod
    def from_json(cls, text: str) -> Plan:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise PlanError(f"plan is not valid JSON: {err}") from None
        return cls.from_dict(data)
