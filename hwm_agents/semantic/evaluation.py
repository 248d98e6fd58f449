"""A labelled instruction set and the accuracy of a planner on it.

Categories:
  paraphrase  one task said in other words (the envs' own paraphrases plus ours): the top-1
              expert of `weights` and a one-step plan are graded;
  composite   multi-step door instructions: the plan is graded against the canonical door plan
              (walk until near_handle -> press until door_ajar -> through until
              passed_door; a through or walk step until door_open may come before the last);
  misleading  one task plus words that name another ("stand still; do not walk or run"): graded
              like paraphrases;
  off_task    requests no expert can serve ("tell me a joke"): the plan must be flagged
              `metadata["low_confidence"]`.
Each item is in the `dev` split (used while choosing card aliases, vocabulary phrases and
thresholds) or the `heldout` split (written before that tuning and not used for it), so the
report shows how much the tuning fitted its own examples.

Run `python benchmarks/planner_speed.py` for the report with latencies; any planner can be graded
with `evaluate(planner)` (e.g. an HTTPChatPlanner against a local model server).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from hwm_agents.semantic.base import Planner
from hwm_agents.semantic.cards import ExpertCard
from hwm_agents.semantic.plan import Plan
from hwm_agents.semantic.vocabulary import task_names

Step = tuple[str, tuple[tuple[str, str], ...], str | None]
"""(expert, binding as sorted (slot, target) pairs, until) of one expected step."""

_WALK_TO = ("walk", (), "near_handle")
_PRESS = ("press", (), "door_ajar")
_PUSHES: tuple[Step, ...] = (("through", (), "door_open"), ("walk", (), "door_open"))
_THROUGH = ("through", (), "passed_door")
DOOR_PLANS: tuple[tuple[Step, ...], ...] = (
    (_WALK_TO, _PRESS, _THROUGH),
    *((_WALK_TO, _PRESS, push, _THROUGH) for push in _PUSHES),
)
"""Acceptable plans for "open the door and walk through it"."""
DOOR_OPEN_PLANS: tuple[tuple[Step, ...], ...] = (
    (_WALK_TO, _PRESS),
    *((_WALK_TO, _PRESS, push) for push in _PUSHES),
)
"""Acceptable plans for "open the door" (without walking through)."""


@dataclass(frozen=True)
class LabelledInstruction:
    """An instruction, the env it is given in, and what a correct planner answers."""

    text: str
    task: str
    category: str
    split: str
    expert: str | None = None
    plans: tuple[tuple[Step, ...], ...] = ()


def _single_step_plans(task: str) -> tuple[tuple[Step, ...], ...]:
    if task == "reach":
        return tuple(
            (("reach", (("goal_rel", "goal"),), until),) for until in (None, "goal_reached")
        )
    return (((task, (), None),),)


Items = list[LabelledInstruction]


def _task_items(task: str, texts: Sequence[str], category: str, split: str) -> Items:
    return [
        LabelledInstruction(t, task, category, split, task, _single_step_plans(task)) for t in texts
    ]


def _door_items(
    texts: Sequence[str], split: str, plans: tuple[tuple[Step, ...], ...] = DOOR_PLANS
) -> Items:
    return [LabelledInstruction(t, "door", "composite", split, None, plans) for t in texts]


def _off_task(texts: Sequence[str], split: str) -> Items:
    return [LabelledInstruction(t, "door", "off_task", split) for t in texts]


def instruction_set() -> tuple[LabelledInstruction, ...]:
    """Every labelled instruction: the envs' paraphrases (dev) plus ours (dev and heldout)."""
    from hwm_envs.instructions import PARAPHRASES

    items: list[LabelledInstruction] = []
    for task, texts in PARAPHRASES.items():
        if task == "door":
            items += _door_items(texts, "dev")
        else:
            items += _task_items(task, texts, "paraphrase", "dev")
    items += _task_items(
        "stand",
        ["Stand still.", "Stay where you are.", "Hold your position without falling."],
        "paraphrase",
        "dev",
    )
    items += _task_items(
        "walk", ["Walk.", "Walk forward.", "Take a walk straight ahead."], "paraphrase", "dev"
    )
    items += _task_items(
        "run",
        ["Run forward.", "Run as fast as possible.", "Race forward at full speed."],
        "paraphrase",
        "dev",
    )
    items += _task_items(
        "reach",
        ["Reach for the goal with your left hand.", "Touch the marker with your hand."],
        "paraphrase",
        "dev",
    )
    items += _door_items(
        [
            "Open the door and go through it.",
            "Walk to the door, push the handle down, then walk through the door.",
            "Walk through the door.",
        ],
        "dev",
    )
    items += _door_items(["Open the door."], "dev", DOOR_OPEN_PLANS)
    items += _task_items("stand", ["Stand still and do not walk away."], "misleading", "dev")
    items += _task_items("walk", ["Walk, do not run."], "misleading", "dev")
    items += _task_items("run", ["Run, don't walk."], "misleading", "dev")
    items += _task_items("reach", ["Touch the target, don't walk."], "misleading", "dev")
    items += _off_task(
        [
            "What's the weather like today?",
            "Bake a chocolate cake.",
            "Write a poem about the sea.",
            "Translate this sentence into French.",
        ],
        "dev",
    )

    # Held out: written before any tuning, never used to choose aliases or thresholds.
    items += _task_items(
        "stand",
        [
            "Don't move, just stand there.",
            "Freeze in place and stay balanced.",
            "Keep both feet on the ground and hold still.",
            "Stand up straight and wait.",
        ],
        "paraphrase",
        "heldout",
    )
    items += _task_items(
        "walk",
        [
            "Walk ahead slowly.",
            "Start walking forward.",
            "March forward at a normal pace.",
            "Head forward on foot at a gentle speed.",
        ],
        "paraphrase",
        "heldout",
    )
    items += _task_items(
        "run",
        ["Run!", "Sprint forward as quickly as possible.", "Go at top speed.", "Jog forward fast."],
        "paraphrase",
        "heldout",
    )
    items += _task_items(
        "reach",
        [
            "Touch the target with your left hand.",
            "Extend your left arm toward the goal.",
            "Place your left palm on the target.",
            "Point at the goal with your left hand and touch it.",
        ],
        "paraphrase",
        "heldout",
    )
    items += _door_items(
        [
            "Walk up to the door, press down on the handle, and walk through the doorway.",
            "Go to the door, open it, and step through.",
            "Get through the door to the other side.",
            "First approach the handle, then turn it, then walk through the door.",
            "Push the handle down and go through the door.",
        ],
        "heldout",
    )
    items += _door_items(
        ["Walk to the door and turn the handle."], "heldout", ((_WALK_TO, _PRESS),)
    )
    items += _task_items("stand", ["Stand still; do not walk or run."], "misleading", "heldout")
    items += _task_items(
        "walk",
        ["Walk forward, you don't need to run.", "Walk forward; the door is not important."],
        "misleading",
        "heldout",
    )
    items += _task_items("run", ["Run forward, don't just walk."], "misleading", "heldout")
    items += _task_items(
        "reach", ["Reach the goal with your hand without walking."], "misleading", "heldout"
    )
    items += _off_task(
        [
            "What time is it?",
            "Tell me a joke.",
            "Compose an email to my boss.",
            "Calculate the square root of two.",
            "Please order a pizza.",
        ],
        "heldout",
    )
    return tuple(items)


def plan_signature(plan: Plan) -> tuple[Step, ...]:
    """A plan as comparable (expert, binding, until) steps."""
    return tuple((s.expert, tuple(sorted(s.binding.items())), s.until) for s in plan.steps)


@dataclass(frozen=True)
class ItemResult:
    item: LabelledInstruction
    top1: str
    signature: tuple[Step, ...]
    low_confidence: bool
    seconds: float

    @property
    def top1_correct(self) -> bool | None:
        return None if self.item.expert is None else self.top1 == self.item.expert

    @property
    def plan_correct(self) -> bool | None:
        return None if not self.item.plans else self.signature in self.item.plans

    @property
    def flag_correct(self) -> bool:
        """Off-task items must be flagged; every other item must not be."""
        return self.low_confidence == (self.item.category == "off_task")


def evaluate(
    planner: Planner,
    cards: Sequence[ExpertCard],
    items: Sequence[LabelledInstruction] | None = None,
) -> list[ItemResult]:
    """Plan every item in its task's env vocabulary; time each plan() call."""
    import time

    results = []
    for item in instruction_set() if items is None else items:
        targets, predicates = task_names(item.task)
        start = time.perf_counter()
        plan = planner.plan(item.text, cards, targets, predicates)
        seconds = time.perf_counter() - start
        top1 = max(plan.weights, key=plan.weights.__getitem__)
        results.append(
            ItemResult(
                item, top1, plan_signature(plan), bool(plan.metadata.get("low_confidence")), seconds
            )
        )
    return results


def accuracy_table(results: Sequence[ItemResult]) -> list[dict[str, Any]]:
    """Per (split, category) and overall: counts and top-1 / plan / flag accuracy."""
    rows = []
    groups = sorted({(r.item.split, r.item.category) for r in results})
    for split, category in [*groups, ("all", "all")]:
        rs = [
            r
            for r in results
            if split == "all" or (r.item.split, r.item.category) == (split, category)
        ]

        def rate(values: list[bool | None]) -> tuple[int, int]:
            graded = [v for v in values if v is not None]
            return sum(graded), len(graded)

        rows.append(
            {
                "split": split,
                "category": category,
                "n": len(rs),
                "top1": rate([r.top1_correct for r in rs]),
                "plan": rate([r.plan_correct for r in rs]),
                "flag": rate([r.flag_correct for r in rs]),
            }
        )
    return rows


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    def cell(pair: tuple[int, int]) -> str:
        hit, n = pair
        return f"{hit}/{n} ({100 * hit / n:.0f}%)" if n else "-"

    lines = [
        "| split | category | n | top-1 expert | plan | low-confidence flag |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['split']} | {r['category']} | {r['n']} | {cell(r['top1'])} | "
            f"{cell(r['plan'])} | {cell(r['flag'])} |"
        )
    return "\n".join(lines)
