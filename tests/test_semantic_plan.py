"""Cards, plans and the shared planner helpers: validation, JSON, the uniform ablation."""

from __future__ import annotations

import json
import math

import pytest

from hwm_agents.experts import library_cards
from hwm_agents.semantic import (
    ExpertCard,
    Plan,
    PlanError,
    PlanStep,
    Stall,
    UniformPlanner,
    make_planner,
    replan,
    softmax_weights,
)
from hwm_agents.semantic.base import check_instruction, check_names
from hwm_agents.semantic.vocabulary import task_names

from helpers import door_plan, one_hot

CARDS = library_cards()
DOOR_TARGETS, DOOR_PREDICATES = task_names("door")  # the names HWM-Door reports


def test_library_cards_are_the_six_experts() -> None:
    by_name = {card.name: card for card in CARDS}
    assert sorted(by_name) == ["press", "reach", "run", "stand", "through", "walk"]
    assert by_name["reach"].target_slot == "goal_rel"
    assert by_name["reach"].obs_parts == ("proprio", "goal_rel")
    # press and through read the door's own parts: they run on HWM-Door only, and bind nothing
    for name in ("press", "through"):
        assert by_name[name].obs_parts == ("proprio", "door", "handle_rel")
        assert by_name[name].target_slot is None
    for name in ("stand", "walk", "run"):
        assert by_name[name].obs_parts == ("proprio",) and by_name[name].target_slot is None
    assert all(card.description and card.aliases for card in CARDS)


def test_card_validation_names_the_problem(tmp_path) -> None:
    with pytest.raises(ValueError, match="lower_snake_case"):
        ExpertCard("Walk", "walk forward")
    with pytest.raises(ValueError, match="description"):
        ExpertCard("walk", "  ")
    with pytest.raises(ValueError, match="target_slot"):
        ExpertCard("reach", "reach", obs_parts=("proprio",), target_slot="goal_rel")
    with pytest.raises(TypeError, match="list of strings"):
        ExpertCard("walk", "walk", aliases="stroll")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown keys"):
        ExpertCard.from_dict({"name": "walk", "description": "walk", "alias": ["stroll"]})
    card = ExpertCard.from_dict(
        {"name": "walk", "description": "walk", "weights_file": "w.safetensors"},
        ignore_unknown=True,
    )
    assert card == ExpertCard.from_dict(card.to_dict())
    bad = tmp_path / "card.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match=str(bad)):
        ExpertCard.from_json_file(bad)


def test_plan_round_trips_through_json() -> None:
    plan = door_plan().validate(CARDS, DOOR_TARGETS, DOOR_PREDICATES)
    text = plan.to_json()
    json.loads(text)
    again = Plan.from_json(text)
    assert again == plan
    assert again.experts == ("walk", "reach", "walk")


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d["steps"][0].update(until="flying"), "unknown predicate 'flying'"),
        (lambda d: d["steps"][1]["binding"].update(goal_rel="window"), "unknown target"),
        (lambda d: d["steps"][1].update(binding={"handle_rel": "door_handle"}), "not a target"),
        (lambda d: d["steps"][0]["weights"].update(fly=0.0), "expected exactly"),
    ],
)
def test_plan_validation_rejects_unknown_names(mutate, message) -> None:
    data = door_plan().to_dict()
    mutate(data)
    with pytest.raises(PlanError, match=message):
        Plan.from_dict(data).validate(CARDS, DOOR_TARGETS, DOOR_PREDICATES)


@pytest.mark.parametrize(
    "weights",
    [{}, {"walk": 0.5}, {"walk": 1.5, "run": -0.5}, {"walk": math.nan}, {"walk": "1"}],
)
def test_step_weights_must_be_a_distribution(weights) -> None:
    with pytest.raises(PlanError):
        PlanStep(weights)


def test_plan_json_errors_are_clear() -> None:
    with pytest.raises(PlanError, match="not valid JSON"):
        Plan.from_json("{")
    with pytest.raises(PlanError, match="lacks keys"):
        Plan.from_json('{"instruction": "x"}')
    with pytest.raises(PlanError, match="at least one"):
        Plan("x", one_hot("walk"), (), "test")


def test_softmax_is_the_papers_formula() -> None:
    w = softmax_weights(["a", "b", "c"], [0.9, 0.5, 0.1], temperature=0.3)
    z = sum(math.exp(s / 0.3) for s in (0.9, 0.5, 0.1))
    assert w == pytest.approx(
        {"a": math.exp(3) / z, "b": math.exp(0.5 / 0.3) / z, "c": math.exp(0.1 / 0.3) / z}
    )
    assert softmax_weights(["a", "b"], [1000.0, 0.0])["a"] == pytest.approx(1.0)  # no overflow
    for bad in (0.0, -1.0, math.inf):
        with pytest.raises(ValueError, match="temperature"):
            softmax_weights(["a"], [1.0], temperature=bad)
    with pytest.raises(ValueError, match="at least one name"):
        softmax_weights([], [])
    with pytest.raises(ValueError, match="one finite score per name"):
        softmax_weights(["a", "b"], [1.0, math.nan])


def test_input_checks() -> None:
    assert check_instruction("  walk \n forward ") == "walk forward"
    with pytest.raises(ValueError, match="empty"):
        check_instruction("   ")
    with pytest.raises(TypeError):
        check_instruction(None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="characters"):
        check_instruction("walk " * 1000)
    assert check_names({"goal": (0, 0, 1)}, "targets") == ("goal",)
    with pytest.raises(TypeError):
        check_names("goal", "targets")
    with pytest.raises(ValueError, match="duplicates"):
        check_names(["goal", "goal"], "targets")


def test_uniform_planner_is_the_ablation() -> None:
    planner = make_planner("uniform")
    assert isinstance(planner, UniformPlanner)
    plan = planner.plan("open the door and walk through it", CARDS, DOOR_TARGETS, DOOR_PREDICATES)
    assert plan.weights == {card.name: 1 / len(CARDS) for card in CARDS}
    assert len(plan.steps) == 1 and plan.steps[0].until is None and not plan.steps[0].binding
    assert planner.weights("anything", CARDS) == plan.weights
    with pytest.raises(ValueError, match="empty"):
        planner.plan("", CARDS)
    with pytest.raises(ValueError, match="unknown planner backend"):
        make_planner("gpt")


def test_replan_passes_the_stall_to_planners_that_take_it() -> None:
    class Recording:
        name = "recording"

        def __init__(self) -> None:
            self.stalls: list[Stall | None] = []

        def weights(self, instruction: str, cards: list[ExpertCard]) -> dict[str, float]:
            return one_hot("walk")

        def plan(self, instruction, cards, targets=(), predicates=(), *, image=None, stall=None):
            self.stalls.append(stall)
            return door_plan("stand")

    class Older:  # written before `stall` existed: asked as at the episode start
        name = "older"

        def weights(self, instruction: str, cards: list[ExpertCard]) -> dict[str, float]:
            return one_hot("walk")

        def plan(self, instruction, cards, targets=(), predicates=()):
            return door_plan("run")

    stall = Stall(door_plan(), 0, {"near_handle": False})
    recording = Recording()
    new = replan(recording, "open the door", CARDS, DOOR_TARGETS, DOOR_PREDICATES, stall)
    assert new.steps[0].expert == "stand" and recording.stalls == [stall]
    assert stall.to_dict()["stalled_step"] == 0 and len(stall.to_dict()["plan"]) == 3
    older = replan(Older(), "open the door", CARDS, DOOR_TARGETS, DOOR_PREDICATES, stall)
    assert older.steps[0].expert == "run"
    uniform = make_planner("uniform")
    assert uniform.plan("go", CARDS, stall=stall) == uniform.plan("go", CARDS)
    with pytest.raises(TypeError, match="stall must be a Stall"):
        uniform.plan("go", CARDS, stall=0)
