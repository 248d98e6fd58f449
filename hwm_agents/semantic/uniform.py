"""UniformPlanner: the "no semantic planning" ablation (paper §4.3) — equal weights, one step."""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import Any

from hwm_agents.semantic.base import (
    Stall,
    check_instruction,
    check_plan_inputs,
    check_stall,
    uniform_weights,
)
from hwm_agents.semantic.cards import ExpertCard, check_cards
from hwm_agents.semantic.plan import Plan, PlanStep


class UniformPlanner:
    """Ignores the instruction: w_i = 1/K, a single step until the episode ends, no binding.

    Inputs are still validated, so swapping it in for another planner fails the same way on bad
    input.
    """

    name = "uniform"

    def weights(self, instruction: str, cards: Sequence[ExpertCard]) -> dict[str, float]:
        check_instruction(instruction)
        return uniform_weights([card.name for card in check_cards(cards)])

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
        """One step of equal weights, whatever the instruction, image or `stall`."""
        check_stall(stall)
        text, cards, targets, predicates = check_plan_inputs(
            instruction, cards, targets, predicates
        )
        weights = uniform_weights([card.name for card in cards])
        plan = Plan(
            text,
            weights,
            (PlanStep(weights, None, {}, text),),
            self.name,
            {"ablation": "no semantic planning", "low_confidence": False},
        )
        return plan.validate(cards, targets, predicates)
