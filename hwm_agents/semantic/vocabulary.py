"""Words for the env names a plan may use: target and predicate descriptions, prerequisites.

Envs name their targets (`env.unwrapped.targets()`) and predicates (`predicates()`) by
identifier; a planner needs them in words to match clauses against, and needs to know that the
handle must be turned before anyone walks through a door. That world knowledge is data here, one
entry per HWM name, so that neither backend hard-codes a task. An unknown name still works: its
words are the identifier with spaces, with no prerequisites.

`HWM_TASKS` mirrors the names each HWM env offers, for the CLI and the instruction set, which
plan without building an env.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field


@dataclass(frozen=True)
class PredicateInfo:
    """One predicate in words.

    description: the clause that makes it true ("push the door open"), matched against clauses.
    phrases: other clauses that make it true ("open the door"), each matched separately.
    requires: predicates that must hold before this one can come true; a planner inserts steps
        for those the plan has not reached yet.
    achieve: the clause a planner plans for an inserted step that must make it true.
    completes_steps: False for conditions that hold throughout (upright): they end no step.
    """

    description: str
    phrases: tuple[str, ...] = ()
    requires: tuple[str, ...] = ()
    achieve: str | None = None
    completes_steps: bool = True


@dataclass(frozen=True)
class Vocabulary:
    """Descriptions of targets and predicates, by name."""

    targets: Mapping[str, str] = field(default_factory=dict)
    predicates: Mapping[str, PredicateInfo] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, info in self.predicates.items():
            if not isinstance(info, PredicateInfo):
                raise TypeError(f"predicate {name!r} must map to a PredicateInfo")
            unknown = [r for r in info.requires if r not in self.predicates]
            if unknown:
                raise ValueError(f"predicate {name!r} requires unknown predicates {unknown}")
        for name, text in self.targets.items():
            if not isinstance(text, str) or not text.strip():
                raise ValueError(f"target {name!r} needs a non-empty description")

    def target_text(self, name: str) -> str:
        return self.targets.get(name) or name.replace("_", " ")

    def predicate_texts(self, name: str) -> tuple[str, ...]:
        """Every clause that describes predicate `name`, description first."""
        info = self.predicate(name)
        extra = (info.achieve,) if info.achieve else ()
        return tuple(dict.fromkeys((info.description, *info.phrases, *extra)))

    def predicate(self, name: str) -> PredicateInfo:
        return self.predicates.get(name) or PredicateInfo(description=name.replace("_", " "))


HWM_VOCABULARY = Vocabulary(
    targets={
        "goal": "the goal, the target point, the marker",
        "door_handle": "the door, its handle, the lever on the door",
        "doorway": "the doorway, the opening to walk through to the other side",
    },
    predicates={
        "upright": PredicateInfo("stay upright on your feet", completes_steps=False),
        "goal_reached": PredicateInfo(
            "reach the target with the left hand", phrases=("touch the goal",)
        ),
        "near_handle": PredicateInfo(
            "walk to the door and stop next to its handle",
            phrases=("approach the door", "go to the door"),
            achieve="walk up to the door",
        ),
        # The lever past the latch ends no step: let go while the door is still shut and the bolt
        # catches again (measured: press then walk at handle_turned relatched in 3 of 5 episodes,
        # README). Once the door stands ajar it cannot latch until it swings shut.
        "handle_turned": PredicateInfo(
            "the door handle pressed down past the latch", completes_steps=False
        ),
        "door_ajar": PredicateInfo(
            "press the door handle down to unlatch the door",
            phrases=(
                "turn the handle",
                "push the handle down",
                "unlatch the door",
                "get the door ajar",
            ),
            requires=("near_handle",),
            achieve="press the door handle down",
        ),
        "door_open": PredicateInfo(
            "push the door open",
            phrases=("open the door", "swing the door open"),
            requires=("door_ajar",),
        ),
        # The latch is what blocks the way: once the door is ajar, pushing on into it opens it
        # (against its spring hinge), so going through needs the door ajar, not a separate step.
        "passed_door": PredicateInfo(
            "walk through the doorway to the other side",
            phrases=("go through the door", "pass through the door", "walk to the other side"),
            requires=("door_ajar",),
            achieve="walk through the doorway",
        ),
    },
)

HWM_TASKS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "stand": ((), ("upright",)),
    "walk": ((), ("upright",)),
    "run": ((), ("upright",)),
    "reach": (("goal",), ("upright", "goal_reached")),
    "door": (
        ("door_handle", "doorway"),
        ("near_handle", "handle_turned", "door_ajar", "door_open", "passed_door", "upright"),
    ),
}
"""task -> (target names, predicate names), as the task's env reports them."""


def task_names(task: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(targets, predicates) of an HWM task, or of all tasks together for task 'all'."""
    if task == "all":
        targets = tuple(dict.fromkeys(t for ts, _ in HWM_TASKS.values() for t in ts))
        predicates = tuple(dict.fromkeys(p for _, ps in HWM_TASKS.values() for p in ps))
        return targets, predicates
    try:
        return HWM_TASKS[task]
    except KeyError:
        raise ValueError(f"unknown task {task!r}; known: {[*HWM_TASKS, 'all']}") from None
