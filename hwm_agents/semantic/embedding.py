"""EmbeddingPlanner: the default, offline semantic layer (MiniLM similarity + softmax).

Weights: cosine similarity between the instruction and every card text (description and each
alias; a card scores its best text), then w = softmax(s / τ), τ = 0.3.

Plans, for composite instructions ("walk to the door, push the handle down, then walk through"):
  1. split the instruction into clauses at punctuation and sequencing words (and, then, ...);
     clauses that forbid something ("do not walk away") are constraints, not steps, and are set
     aside; clauses that match no expert (best similarity below `min_similarity`) are ignored
     when another clause matches;
  2. each clause gets the weights of its own similarities, and the env predicate it describes
     best as its completion condition (if any is similar enough);
  3. prerequisites the plan skipped are inserted from the vocabulary ("go through the door"
     needs the handle turned, which needs the robot at the handle), and steps whose predicate
     already holds are dropped;
  4. a step whose top expert has a target slot binds it to the env target its clause names (or
     the one the previous step bound, for "push it open");
  5. consecutive steps of the same expert and binding merge.
Everything is a deterministic function of the instruction, the cards and the names given.
"""

from __future__ import annotations

import re
from collections import OrderedDict
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from hwm_agents.semantic.base import (
    TAU,
    Stall,
    check_instruction,
    check_plan_inputs,
    check_stall,
    check_temperature,
    softmax_weights,
)
from hwm_agents.semantic.cards import ExpertCard, check_cards
from hwm_agents.semantic.plan import Plan, PlanStep
from hwm_agents.semantic.vocabulary import HWM_VOCABULARY, Vocabulary

if TYPE_CHECKING:
    from hwm_agents.semantic.encoder import MiniLMEncoder

# Sentence ends (not decimal points), commas, semicolons and sequencing words separate steps.
_SPLIT = re.compile(
    r"(?<!\d)[.!?](?!\d)|[,;:]|\b(?:and\s+then|after\s+that|afterwards|and|then|finally)\b",
    re.IGNORECASE,
)
_FILLER = re.compile(r"^(?:(?:and|then|first|finally|now|please|just|also|so)\b[\s,]*)+", re.I)
_NEGATION = re.compile(
    r"^(?:you\s+)?(?:do\s+not|don't|dont|never|not|no|without|avoid|there\s+is\s+no\s+need)\b",
    re.IGNORECASE,
)


@dataclass(frozen=True)
class Clause:
    """One piece of an instruction; `negated` clauses say what not to do."""

    text: str
    negated: bool = False


def split_clauses(instruction: str) -> list[Clause]:
    """Split an instruction into clauses, in order, with filler words stripped."""
    text = check_instruction(instruction).replace("’", "'")
    clauses = []
    for piece in _SPLIT.split(text):
        piece = _FILLER.sub("", piece.strip()).strip(" ,")
        if piece:
            clauses.append(Clause(piece, negated=bool(_NEGATION.match(piece))))
    return clauses


@dataclass
class _Draft:
    clause: str
    sims: np.ndarray  # similarity to each card
    until: str | None
    implied: bool


class EmbeddingPlanner:
    """Offline planner over the packaged MiniLM encoder; see the module docstring.

    encoder: a MiniLMEncoder; None loads the packaged one (once per process) on first use.
    temperature: τ of the softmax over similarities (paper: 0.3).
    vocabulary: words and prerequisites for target and predicate names.
    min_similarity: a clause whose best card similarity is below this matches no expert; a plan
        none of whose clauses match is flagged `metadata["low_confidence"]`.
    predicate_similarity: least similarity for a clause to take a predicate as its `until`.
    target_similarity: least similarity for a clause to name a target; below it a step keeps the
        target the previous step bound.
    image: accepted by `plan` for interface compatibility and ignored (text only).
    """

    name = "embedding"

    def __init__(
        self,
        encoder: MiniLMEncoder | None = None,
        temperature: float = TAU,
        vocabulary: Vocabulary = HWM_VOCABULARY,
        min_similarity: float = 0.4,
        predicate_similarity: float = 0.5,
        target_similarity: float = 0.45,
        cache_size: int = 4096,
    ) -> None:
        self.temperature = check_temperature(temperature)
        if not isinstance(vocabulary, Vocabulary):
            raise TypeError(f"vocabulary must be a Vocabulary, got {type(vocabulary).__name__}")
        for label, value in [
            ("min_similarity", min_similarity),
            ("predicate_similarity", predicate_similarity),
            ("target_similarity", target_similarity),
        ]:
            if not isinstance(value, (int, float)) or not -1.0 <= value <= 1.0:
                raise ValueError(f"{label} is a cosine similarity in [-1, 1], got {value!r}")
        if not isinstance(cache_size, int) or cache_size < 1:
            raise ValueError(f"cache_size must be a positive int, got {cache_size!r}")
        self._encoder = encoder
        self.vocabulary = vocabulary
        self.min_similarity = float(min_similarity)
        self.predicate_similarity = float(predicate_similarity)
        self.target_similarity = float(target_similarity)
        self._cache: OrderedDict[str, np.ndarray] = OrderedDict()
        self._cache_size = cache_size

    @property
    def encoder(self) -> MiniLMEncoder:
        if self._encoder is None:
            from hwm_agents.semantic.encoder import default_encoder

            self._encoder = default_encoder()
        return self._encoder

    def _embed(self, texts: Sequence[str]) -> np.ndarray:
        """Embeddings of `texts`, from an LRU cache (card texts and repeated clauses recur).

        One text per forward pass: batching pads texts to a common length, which changes float
        rounding, and a text's embedding must not depend on its neighbours for plans to be
        reproducible bit for bit.
        """
        for text in dict.fromkeys(texts):
            if text not in self._cache:
                self._cache[text] = self.encoder.encode([text])[0]
            self._cache.move_to_end(text)
        out = np.stack([self._cache[t] for t in texts])
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return out

    def _best_of(self, queries: Sequence[str], groups: Sequence[Sequence[str]]) -> np.ndarray:
        """(len(queries), len(groups)): each group's best cosine similarity to each query."""
        flat = [text for group in groups for text in group]
        sims = self._embed(queries) @ self._embed(flat).T
        starts = np.cumsum([0] + [len(g) for g in groups[:-1]])
        return np.maximum.reduceat(sims, starts, axis=1).astype(np.float64)

    def similarities(self, texts: Sequence[str], cards: Sequence[ExpertCard]) -> np.ndarray:
        """(len(texts), len(cards)) cosine scores: each card's best text against each text."""
        return self._best_of(texts, [card.texts for card in check_cards(cards)])

    def _instruction_scores(
        self, text: str, clauses: list[Clause], cards: tuple[ExpertCard, ...]
    ) -> np.ndarray:
        """cos(the instruction less its clauses that forbid things, card texts): a forbidding
        clause scores highest what it forbids. Zeros (uniform w) when every clause forbids
        something: nothing then says what to do. `clauses`: `split_clauses(text)`."""
        if all(c.negated for c in clauses):
            return np.zeros(len(cards))
        if any(c.negated for c in clauses):
            text = ", ".join(c.text for c in clauses if not c.negated)
        return self.similarities([text], cards)[0]

    def weights(self, instruction: str, cards: Sequence[ExpertCard]) -> dict[str, float]:
        """w = softmax(cos(instruction, card texts) / τ) over `cards`."""
        text = check_instruction(instruction)
        cards = check_cards(cards)
        sims = self._instruction_scores(text, split_clauses(text), cards)
        return softmax_weights([c.name for c in cards], sims, self.temperature)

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
        """Plan `instruction` over `cards`; steps bind only `targets`, wait only on `predicates`.

        The plan is a function of the instruction and the names: asked again after a `stall` it
        answers the same plan, which the runner resumes after its last step whose predicate
        holds."""
        check_stall(stall)
        text, cards, targets, predicates = check_plan_inputs(
            instruction, cards, targets, predicates
        )
        names = [card.name for card in cards]

        clauses = split_clauses(text)
        negated = [c.text for c in clauses if c.negated]
        affirmative = [c.text for c in clauses if not c.negated]
        forbids_only = not affirmative  # "Do not walk.": one uniform step, flagged below
        affirmative = affirmative or [text]
        instruction_sims = self._instruction_scores(text, clauses, cards)
        # One clause is the whole instruction: score it as such, so its step weights equal w.
        sims = (
            instruction_sims[None]
            if len(affirmative) == 1
            else self.similarities(affirmative, cards)
        )
        best = sims.max(axis=1)
        keep = best >= self.min_similarity
        low_confidence = not bool(keep.any())
        if low_confidence:  # nothing fits: still answer (flagged), from every clause
            keep[:] = True
        ignored = [c for c, k in zip(affirmative, keep, strict=True) if not k]
        kept = [(c, s) for c, s, k in zip(affirmative, sims, keep, strict=True) if k]

        ends = [p for p in predicates if self.vocabulary.predicate(p).completes_steps]
        untils = [None] if forbids_only else self._match_predicates([c for c, _ in kept], ends)
        drafts, dropped = self._with_prerequisites(
            [_Draft(c, s, u, False) for (c, s), u in zip(kept, untils, strict=True)],
            cards,
            set(predicates),
        )
        steps, implied = self._build_steps(drafts, cards, targets)
        metadata: dict[str, Any] = {
            "temperature": self.temperature,
            "encoder": "all-MiniLM-L6-v2",
            "best_similarity": round(float(best.max()), 4),
            "low_confidence": low_confidence,
            "negated_clauses": negated,
            "ignored_clauses": ignored,
            "dropped_clauses": dropped,
            "implied_steps": implied,
            # No predicate ends these, so the steps after them are reached only by replanning.
            "unending_steps": [i for i, s in enumerate(steps[:-1]) if s.until is None],
        }
        plan_weights = softmax_weights(names, instruction_sims, self.temperature)
        plan = Plan(text, plan_weights, tuple(steps), self.name, metadata)
        return plan.validate(cards, targets, predicates)

    def _match_predicates(self, clauses: list[str], ends: list[str]) -> list[str | None]:
        """The predicate each clause describes best, if similar enough, else None."""
        if not ends or not clauses:
            return [None] * len(clauses)
        sims = self._best_of(clauses, [self.vocabulary.predicate_texts(p) for p in ends])
        return [
            ends[int(row.argmax())] if row.max() >= self.predicate_similarity else None
            for row in sims
        ]

    def _with_prerequisites(
        self, drafts: list[_Draft], cards: tuple[ExpertCard, ...], available: set[str]
    ) -> tuple[list[_Draft], list[str]]:
        """Insert steps for unmet prerequisites; drop steps whose predicate already holds."""
        out: list[_Draft] = []
        dropped: list[str] = []
        achieved: set[str] = set()

        def missing(name: str, seen: set[str]) -> list[str]:
            chain: list[str] = []
            for req in self.vocabulary.predicate(name).requires:
                if req in available and req not in achieved and req not in seen:
                    seen.add(req)
                    chain += [*missing(req, seen), req]
            return chain

        for draft in drafts:
            if draft.until is not None and draft.until in achieved:
                dropped.append(draft.clause)
                continue
            if draft.until is not None:
                for req in missing(draft.until, set()):
                    info = self.vocabulary.predicate(req)
                    clause = info.achieve or info.description
                    out.append(_Draft(clause, self.similarities([clause], cards)[0], req, True))
                    achieved.add(req)
                achieved.add(draft.until)
            out.append(draft)
        return out, dropped

    def _build_steps(
        self, drafts: list[_Draft], cards: tuple[ExpertCard, ...], targets: tuple[str, ...]
    ) -> tuple[list[PlanStep], list[int]]:
        names = [card.name for card in cards]
        target_sims = (
            self._best_of(
                [d.clause for d in drafts], [[self.vocabulary.target_text(t)] for t in targets]
            )
            if targets
            else None
        )
        steps: list[PlanStep] = []
        implied: list[bool] = []
        bound: dict[str, str] = {}
        for i, draft in enumerate(drafts):
            card = cards[int(draft.sims.argmax())]
            binding: dict[str, str] = {}
            if card.target_slot and target_sims is not None:
                row = target_sims[i]
                if row.max() >= self.target_similarity or card.target_slot not in bound:
                    bound[card.target_slot] = targets[int(row.argmax())]
                binding = {card.target_slot: bound[card.target_slot]}
            step = PlanStep(
                softmax_weights(names, draft.sims, self.temperature),
                draft.until,
                binding,
                draft.clause,
            )
            prev = steps[-1] if steps else None
            if (
                prev is not None
                and prev.expert == step.expert
                and prev.binding == step.binding
                and prev.until in (None, step.until)
            ):
                mixed = {n: (prev.weights[n] + step.weights[n]) / 2 for n in names}
                steps[-1] = PlanStep(
                    mixed, step.until, step.binding, f"{prev.clause}; {step.clause}"
                )
                implied[-1] = implied[-1] and draft.implied
                continue
            steps.append(step)
            implied.append(draft.implied)
        return steps, [i for i, flag in enumerate(implied) if flag]
