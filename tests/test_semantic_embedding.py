"""EmbeddingPlanner: accuracy on the labelled instruction set, plans, determinism — offline.

Every test here runs with sockets blocked: embedding planning must never touch the network.
"""

from __future__ import annotations

import socket
from collections.abc import Iterator

import numpy as np
import pytest

from hwm_agents.experts import library_cards
from hwm_agents.semantic import EmbeddingPlanner, ExpertCard, PredicateInfo, Stall, Vocabulary
from hwm_agents.semantic.embedding import split_clauses
from hwm_agents.semantic.encoder import default_encoder
from hwm_agents.semantic.evaluation import (
    DOOR_PLANS,
    accuracy_table,
    evaluate,
    format_table,
    instruction_set,
    plan_signature,
)
from hwm_agents.semantic.vocabulary import HWM_TASKS, task_names

CARDS = library_cards()
DOOR = task_names("door")
NAMES = [card.name for card in CARDS]


@pytest.fixture(scope="module", autouse=True)
def _no_network() -> Iterator[None]:
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("embedding planning tried to use the network")

    with pytest.MonkeyPatch.context() as mp:
        for name in ("connect", "connect_ex", "sendto"):
            mp.setattr(socket.socket, name, refuse)
        mp.setattr(socket, "create_connection", refuse)
        mp.setattr(socket, "getaddrinfo", refuse)
        yield


@pytest.fixture(scope="module")
def planner() -> EmbeddingPlanner:
    return EmbeddingPlanner(encoder=default_encoder())


@pytest.fixture(scope="module")
def results(planner: EmbeddingPlanner):
    return evaluate(planner, CARDS)


def _rate(results, split: str, category: str, key: str) -> float:
    rows = {(r["split"], r["category"]): r for r in accuracy_table(results)}
    hit, n = rows[(split, category)][key]
    assert n > 0
    return hit / n


def test_instruction_set_covers_every_task_and_category() -> None:
    items = instruction_set()
    assert {i.task for i in items} == set(HWM_TASKS)
    assert {i.category for i in items} == {"paraphrase", "composite", "misleading", "off_task"}
    for split in ("dev", "heldout"):
        assert {i.category for i in items if i.split == split} == {
            "paraphrase",
            "composite",
            "misleading",
            "off_task",
        }
    assert len({i.text for i in items}) == len(items)


@pytest.mark.parametrize("split", ["dev", "heldout"])
def test_accuracy_on_the_instruction_set(results, split: str) -> None:
    # Measured 100% on both splits but 4/5 plans of heldout misleading (docs/semantic-planner.md,
    # "Accuracy and speed"); the bars leave room for a changed paraphrase in hwm_envs without
    # letting a broken planner through.
    print("\n" + format_table(accuracy_table(results)))
    assert _rate(results, split, "paraphrase", "top1") >= 0.9
    assert _rate(results, split, "paraphrase", "plan") >= 0.9
    assert _rate(results, split, "misleading", "top1") >= 0.75
    assert _rate(results, split, "composite", "plan") >= 0.8
    assert _rate(results, split, "off_task", "flag") >= 0.75
    on_task = [r for r in results if r.item.split == split and r.item.category != "off_task"]
    assert sum(r.low_confidence for r in on_task) <= 1  # no crying wolf on real instructions


def test_canonical_door_plan(planner: EmbeddingPlanner) -> None:
    plan = planner.plan("Walk to the door, push the handle down, then walk through.", CARDS, *DOOR)
    assert plan_signature(plan) == DOOR_PLANS[0]
    # press reads the handle itself; "push the handle down" ends only once the door is ajar
    assert plan.steps[1].binding == {} and plan.steps[1].until == "door_ajar"
    assert plan.metadata["implied_steps"] == []
    # Only the door env's names, and it serializes.
    assert plan == type(plan).from_json(plan.to_json())


def test_implied_steps_come_from_prerequisites(planner: EmbeddingPlanner) -> None:
    plan = planner.plan("Go through the door.", CARDS, *DOOR)
    assert plan_signature(plan) == DOOR_PLANS[0]
    assert plan.metadata["implied_steps"] == [0, 1]
    # Without the door's predicates the same words cannot become a door plan.
    walk_env = planner.plan("Go through the door.", CARDS, *task_names("walk"))
    assert len(walk_env.steps) == 1 and walk_env.steps[0].until is None


def test_weights_are_a_distribution_over_the_cards(planner: EmbeddingPlanner) -> None:
    for text in ["Sprint!", "Tell me a joke.", "open the door and walk through it"]:
        w = planner.weights(text, CARDS)
        assert list(w) == [c.name for c in CARDS]
        assert all(v >= 0 for v in w.values()) and sum(w.values()) == pytest.approx(1.0)


def test_weights_are_the_softmax_of_similarities(planner: EmbeddingPlanner) -> None:
    text = "Run ahead quickly."
    sims = planner.similarities([text], CARDS)[0]
    expected = np.exp(sims / 0.3) / np.exp(sims / 0.3).sum()
    assert list(planner.weights(text, CARDS).values()) == pytest.approx(list(expected))
    sharper = EmbeddingPlanner(encoder=default_encoder(), temperature=0.05)
    assert max(sharper.weights(text, CARDS).values()) > max(expected)


def test_single_clause_plan_step_has_the_instruction_weights(planner: EmbeddingPlanner) -> None:
    plan = planner.plan("Stroll ahead at about one meter per second.", CARDS, *task_names("walk"))
    assert len(plan.steps) == 1 and plan.steps[0].weights == plan.weights


def test_negated_clauses_are_constraints_not_steps(planner: EmbeddingPlanner) -> None:
    plan = planner.plan("Stand still and do not walk away.", CARDS, *task_names("stand"))
    assert plan.experts == ("stand",)
    assert plan.metadata["negated_clauses"] == ["do not walk away"]
    assert max(plan.weights, key=plan.weights.get) == "stand"


def test_an_instruction_that_only_forbids_plans_nothing_in_particular(
    planner: EmbeddingPlanner,
) -> None:
    plan = planner.plan("Do not walk.", CARDS, *DOOR)  # it scored walk highest, the forbidden one
    assert plan.metadata["low_confidence"] is True and len(plan.steps) == 1
    assert plan.steps[0].until is None
    for weights in (plan.weights, plan.steps[0].weights, planner.weights("Do not walk.", CARDS)):
        assert weights == pytest.approx(dict.fromkeys(NAMES, 1 / len(NAMES)))


def test_off_task_instruction_is_flagged_but_still_valid(planner: EmbeddingPlanner) -> None:
    plan = planner.plan("Compose an email to my boss.", CARDS, *DOOR)
    assert plan.metadata["low_confidence"] is True
    assert sum(plan.weights.values()) == pytest.approx(1.0)
    assert max(plan.weights.values()) < 0.5  # no expert stands out


def test_deterministic(planner: EmbeddingPlanner) -> None:
    text = "Approach the door, turn the handle, push it open and walk to the other side."
    fresh = EmbeddingPlanner(encoder=default_encoder())
    assert planner.plan(text, CARDS, *DOOR).to_json() == fresh.plan(text, CARDS, *DOOR).to_json()
    assert planner.plan(text, CARDS, *DOOR) == planner.plan(text, CARDS, *DOOR)
    # asked again after a stall, it answers the same plan (the runner skips what is done)
    first = planner.plan(text, CARDS, *DOOR)
    stall = Stall(first, 1, dict.fromkeys(DOOR[1], False))
    assert planner.plan(text, CARDS, *DOOR, stall=stall) == first


class CountingEncoder:
    """An encoder that records every text it is asked to encode."""

    def __init__(self, inner: object) -> None:
        self.inner, self.texts = inner, []

    def encode(self, texts: list[str]) -> np.ndarray:
        self.texts.extend(texts)
        return self.inner.encode(texts)


def test_embeddings_are_cached_per_text_and_evicted_least_recent_first(
    planner: EmbeddingPlanner,
) -> None:
    counting = CountingEncoder(planner.encoder)
    cached = EmbeddingPlanner(encoder=counting)
    text = "Approach the door, turn the handle, push it open and walk to the other side."
    first = cached.plan(text, CARDS, *DOOR)
    encoded = len(counting.texts)
    assert encoded == len(set(counting.texts)) > len(CARDS)  # each text once
    assert cached.plan(text, CARDS, *DOOR) == first and len(counting.texts) == encoded
    small = EmbeddingPlanner(encoder=counting, cache_size=2)
    small._embed(["walk", "stand"])
    small._embed(["walk"])  # now the more recent of the two
    small._embed(["reach"])  # evicts "stand"
    counting.texts.clear()
    small._embed(["walk", "stand", "reach"])
    assert counting.texts == ["stand"]


def test_split_clauses() -> None:
    assert [
        c.text for c in split_clauses("Walk to the door, push the handle down, then walk through.")
    ] == ["Walk to the door", "push the handle down", "walk through"]
    clauses = split_clauses("Don’t move, just stand there. Walk 1.5 m and then stop")
    assert [(c.text, c.negated) for c in clauses] == [
        ("Don't move", True),
        ("stand there", False),
        ("Walk 1.5 m", False),
        ("stop", False),
    ]


def test_custom_cards_and_vocabulary(planner: EmbeddingPlanner) -> None:
    cards = (
        ExpertCard("wave", "Wave the right hand to say hello.", ("greet someone",)),
        ExpertCard(
            "point",
            "Point at an object with the right hand.",
            ("indicate",),
            obs_parts=("proprio", "object_rel"),
            target_slot="object_rel",
        ),
    )
    vocab = Vocabulary(
        targets={"red_ball": "the red ball"},
        predicates={"ball_seen": PredicateInfo("point at the red ball")},
    )
    custom = EmbeddingPlanner(encoder=default_encoder(), vocabulary=vocab)
    plan = custom.plan("Say hello, then point at the red ball.", cards, ["red_ball"], ["ball_seen"])
    assert plan.experts == ("wave", "point")
    assert plan.steps[1].binding == {"object_rel": "red_ball"}
    assert plan.steps[1].until == "ball_seen"


def test_bad_arguments_raise_clear_errors(planner: EmbeddingPlanner) -> None:
    with pytest.raises(ValueError, match="empty"):
        planner.plan("", CARDS)
    with pytest.raises(ValueError, match="cards is empty"):
        planner.weights("walk", [])
    with pytest.raises(TypeError, match="ExpertCard"):
        planner.weights("walk", ["walk"])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="unique"):
        planner.weights("walk", [CARDS[0], CARDS[0]])
    with pytest.raises(ValueError, match="temperature"):
        EmbeddingPlanner(temperature=0)
    with pytest.raises(ValueError, match="min_similarity"):
        EmbeddingPlanner(min_similarity=2.0)


def test_library_matches_the_envs() -> None:
    """HWM_TASKS mirrors each env's targets() and predicates()."""
    import gymnasium as gym

    import hwm_envs  # noqa: F401  (registers the ids)

    for task, (targets, predicates) in HWM_TASKS.items():
        env = gym.make(f"HWM-{task.capitalize()}-v0")
        try:
            env.reset(seed=0)
            assert sorted(env.unwrapped.targets()) == sorted(targets), task
            assert sorted(env.unwrapped.predicates()) == sorted(predicates), task
        finally:
            env.close()
