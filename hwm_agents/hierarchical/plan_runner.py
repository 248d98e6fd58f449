"""PlanRunner: executes a Plan step by step against the env's predicates (closed-loop feedback).

Each env step the agent calls `update(env.unwrapped.predicates())` and acts with the step it
returns: its expert weights w and its binding (which env observation part feeds an expert's
target slot). A step ends when its `until` predicate holds; several steps may end in one update
when their predicates already hold (the plan skips work that is done, e.g. after a replan). A
step that has not ended within `stall_steps` updates has stalled: the runner asks `replan` for a
new plan and starts it after its last step whose predicate holds now (`resume_index`), so that
progress the env still shows (the door ajar) is not redone because an earlier step's condition
has lapsed since (the hand near the handle). A replanned plan lasts to the episode end: `reset()`
starts the next episode from the episode plan, the one the runner was built or reset with.
Without a replan callback, or when it answers None, the stalled step is kept and its timer
restarts. A step with no predicate lasts to the episode end and never stalls; the last step
stays current once its predicate holds (`done`).

    runner = PlanRunner.for_env(plan, env, library_cards(), replan=my_replan)
    runner.reset()
    step = runner.update(env.unwrapped.predicates())
    w, binding = runner.weight_vector(), runner.binding   # binding: {"goal_rel": "handle_rel"}
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from hwm_agents.semantic.base import check_names
from hwm_agents.semantic.cards import ExpertCard, check_cards
from hwm_agents.semantic.plan import Plan, PlanError, PlanStep

if TYPE_CHECKING:
    import gymnasium as gym

STALL_STEPS = 200
"""Updates a step may run without its predicate holding before it counts as stalled (4 s at
50 Hz: long enough to walk to the door from the start pose)."""

ReplanFn = Callable[[Plan, int, Mapping[str, bool]], "Plan | None"]
"""(current plan, index of the stalled step, predicates now) → a new plan, or None to keep on."""


class PlanRunner:
    """The current step of a Plan, advanced by predicates and replanned when it stalls.

    plan: the plan to run; validated against `cards`, `targets`, `predicates`, `target_parts`.
    cards: the experts, in the order the agent fuses them (`weight_vector` uses it).
    predicates: the env's predicate names (a mapping such as `env.predicates()` gives its keys).
    target_parts: env target name → observation part (`env.unwrapped.target_parts`); a binding
        must name a target that has a part, since that part is what the expert is fed.
    targets: the env's target names; default: the keys of `target_parts`.
    replan: called on a stall (see `ReplanFn`); None keeps stalled steps (`stalls_kept` counts).
    stall_steps: see `STALL_STEPS`.
    """

    def __init__(
        self,
        plan: Plan,
        cards: Sequence[ExpertCard],
        predicates: Collection[str] | Mapping[str, Any],
        target_parts: Mapping[str, str],
        *,
        targets: Collection[str] | Mapping[str, Any] | None = None,
        replan: ReplanFn | None = None,
        stall_steps: int = STALL_STEPS,
    ) -> None:
        self.cards = check_cards(cards)
        self.expert_names = tuple(card.name for card in self.cards)
        self.predicate_names = check_names(predicates, "predicates")
        if not isinstance(target_parts, Mapping) or not all(
            isinstance(k, str) and isinstance(v, str) and k and v for k, v in target_parts.items()
        ):
            raise TypeError(
                f"target_parts must map target name -> observation part name, got {target_parts!r}"
            )
        self.target_parts = dict(target_parts)
        self.target_names = check_names(targets if targets is not None else target_parts, "targets")
        if replan is not None and not callable(replan):
            raise TypeError(
                f"replan must be callable (plan, step_index, predicates) -> Plan | "
                f"None, or None; got {type(replan).__name__}"
            )
        if isinstance(stall_steps, bool) or not isinstance(stall_steps, int) or stall_steps < 1:
            raise ValueError(f"stall_steps must be a positive int, got {stall_steps!r}")
        self.replan_fn = replan
        self.stall_steps = stall_steps
        self.reset(plan)

    @classmethod
    def for_env(
        cls, plan: Plan, env: gym.Env, cards: Sequence[ExpertCard], **kwargs: Any
    ) -> PlanRunner:
        """A runner checked against `env`'s predicates, targets and target parts."""
        base = env.unwrapped
        for attribute in ("predicates", "targets", "target_parts"):
            if not hasattr(base, attribute):
                raise TypeError(
                    f"{type(base).__name__} has no {attribute!r}; PlanRunner needs "
                    "an HWM env (hwm_envs)"
                )
        return cls(
            plan, cards, base.predicates(), base.target_parts, targets=base.targets(), **kwargs
        )

    # --- episode control -----------------------------------------------------------------------

    def reset(self, plan: Plan | None = None) -> PlanStep:
        """Start an episode at step 0 of `plan`, which becomes the episode plan (default: the
        episode plan, not a replanned one); counters restart."""
        if plan is not None:
            self.episode_plan = self._checked(plan)
        self.plan = self.episode_plan
        self.index = 0
        self.steps_in_step = 0
        self.updates = 0
        self.advances = 0
        self.stalls = 0
        self.replans = 0
        self.stalls_kept = 0
        self.done = False
        return self.step

    def update(self, predicates: Mapping[str, bool]) -> PlanStep:
        """Advance on the predicates of the current state; returns the step to act with now."""
        if not isinstance(predicates, Mapping):
            raise TypeError(
                f"predicates must be a mapping name -> bool (env.unwrapped."
                f"predicates()), got {type(predicates).__name__}"
            )
        self.updates += 1
        self._advance(predicates)
        if self.done or self.step.until is None:
            return self.step
        self.steps_in_step += 1
        if self.steps_in_step >= self.stall_steps:
            self._stalled(predicates)
        return self.step

    # --- what the agent reads --------------------------------------------------------------------

    @property
    def step(self) -> PlanStep:
        return self.plan.steps[self.index]

    @property
    def weights(self) -> dict[str, float]:
        """The current step's expert weights, by name."""
        return dict(self.step.weights)

    def weight_vector(self, dtype: np.dtype | type = np.float32) -> np.ndarray:
        """The current step's weights as a vector (N,) in the cards' order, for the fusion."""
        weights = self.step.weights
        return np.array([weights[name] for name in self.expert_names], dtype=dtype)

    @property
    def binding(self) -> dict[str, str]:
        """Expert target slot → the env observation part that feeds it, for the current step."""
        return {slot: self.target_parts[target] for slot, target in self.step.binding.items()}

    @property
    def log(self) -> dict[str, Any]:
        """Counters for the agent's metrics and episode logs."""
        return {
            "plan_step": self.index,
            "plan_steps": len(self.plan.steps),
            "plan_expert": self.step.expert,
            "steps_in_step": self.steps_in_step,
            "plan_done": self.done,
            "advances": self.advances,
            "stalls": self.stalls,
            "replans": self.replans,
            "stalls_kept": self.stalls_kept,
        }

    # --- internals -------------------------------------------------------------------------------

    def _checked(self, plan: Plan) -> Plan:
        if not isinstance(plan, Plan):
            raise TypeError(f"expected a Plan, got {type(plan).__name__}")
        plan.validate(self.cards, self.target_names, self.predicate_names)
        for i, step in enumerate(plan.steps):
            for slot, target in step.binding.items():
                if target not in self.target_parts:
                    raise PlanError(
                        f"step {i} binds {slot!r} to target {target!r}, which the env does not "
                        f"publish as an observation part (target_parts: {self.target_parts}); "
                        "an expert can only be fed a target it can observe"
                    )
        return plan

    def _holds(self, predicates: Mapping[str, bool], name: str) -> bool:
        if name not in predicates:
            raise KeyError(
                f"the plan's step {self.index} waits on predicate {name!r}, missing "
                f"from the predicates given to update() (got {sorted(predicates)})"
            )
        value = predicates[name]
        if not isinstance(value, (bool, np.bool_)):
            raise TypeError(f"predicate {name!r} must be a bool, got {value!r}")
        return bool(value)

    def _advance(self, predicates: Mapping[str, bool]) -> None:
        while (
            not self.done
            and self.step.until is not None
            and self._holds(predicates, self.step.until)
        ):
            if self.index == len(self.plan.steps) - 1:
                self.done = True
            else:
                self.index += 1
                self.advances += 1
            self.steps_in_step = 0

    def _stalled(self, predicates: Mapping[str, bool]) -> None:
        self.stalls += 1
        self.steps_in_step = 0
        new_plan = None
        if self.replan_fn is not None:
            new_plan = self.replan_fn(self.plan, self.index, dict(predicates))
        if new_plan is None:
            self.stalls_kept += 1
            return
        self.plan = self._checked(new_plan)
        self.index = resume_index(self.plan, lambda name: self._holds(predicates, name))
        self.replans += 1
        self._advance(predicates)


def resume_index(plan: Plan, holds: Callable[[str], bool]) -> int:
    """Where a plan given mid-episode starts: the step after its last one whose predicate holds
    now (the last step itself if that one holds: the runner then finds the plan done), else 0.
    A later step's predicate holding (the door ajar) means the steps before it are done, even
    where their own predicates have lapsed since (the hand near the handle)."""
    held = [i for i, step in enumerate(plan.steps) if step.until is not None and holds(step.until)]
    return min(held[-1] + 1, len(plan.steps) - 1) if held else 0
