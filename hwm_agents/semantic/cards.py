"""ExpertCard: what the semantic layer knows about one expert — its words, not its weights.

A planner matches instructions against `description` and `aliases`; the agent feeds the expert the
observation parts it names, and binds an env target to its `target_slot` when a plan says so.
The library's cards are JSON files beside the checkpoints (`zoo/experts/<name>/card.json`).
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_FIELDS = ("name", "description", "aliases", "obs_parts", "target_slot")


def _text_tuple(value: Any, what: str, *, allow_empty: bool) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise TypeError(f"{what} must be a list of strings, got {type(value).__name__}")
    items = tuple(value)
    if not allow_empty and not items:
        raise ValueError(f"{what} must not be empty")
    for item in items:
        if not isinstance(item, str) or not item.strip():
            raise ValueError(f"{what} holds {item!r}; every entry must be a non-empty string")
    if len(set(items)) != len(items):
        raise ValueError(f"{what} holds duplicates: {list(items)}")
    return items


@dataclass(frozen=True)
class ExpertCard:
    """The semantic fields of one expert.

    name: identifier the planner's weights use (lower_snake_case).
    description: one sentence saying what the expert does; the main text matched.
    aliases: other ways people ask for it ("sprint", "dash"); each is matched separately.
    obs_parts: observation parts it consumes, by the env's `obs_layout` names.
    target_slot: the obs part a plan may bind to an env target (reach's `goal_rel`), or None.
    """

    name: str
    description: str
    aliases: tuple[str, ...] = ()
    obs_parts: tuple[str, ...] = ("proprio",)
    target_slot: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.match(self.name):
            raise ValueError(f"card name {self.name!r} must be lower_snake_case, e.g. 'walk'")
        if not isinstance(self.description, str) or not self.description.strip():
            raise ValueError(f"card {self.name!r}: description must be a non-empty string")
        object.__setattr__(
            self,
            "aliases",
            _text_tuple(self.aliases, f"card {self.name!r} aliases", allow_empty=True),
        )
        object.__setattr__(
            self,
            "obs_parts",
            _text_tuple(self.obs_parts, f"card {self.name!r} obs_parts", allow_empty=False),
        )
        if self.target_slot is not None and self.target_slot not in self.obs_parts:
            raise ValueError(
                f"card {self.name!r}: target_slot {self.target_slot!r} must be one of its "
                f"obs_parts {list(self.obs_parts)} (the slot is an observation part it reads)"
            )

    @property
    def texts(self) -> tuple[str, ...]:
        """Every phrase a planner matches: the description first, then the aliases."""
        return (self.description, *self.aliases)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "description": self.description,
            "aliases": list(self.aliases),
            "obs_parts": list(self.obs_parts),
            "target_slot": self.target_slot,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, ignore_unknown: bool = False) -> ExpertCard:
        """Build a card from JSON data; unknown keys are an error unless `ignore_unknown`.

        Strict by default so a misspelt key ("alias") fails loudly instead of vanishing; a reader
        of a card that also carries checkpoint fields passes `ignore_unknown=True`.
        """
        if not isinstance(data, Mapping):
            raise TypeError(f"a card must be a JSON object, got {type(data).__name__}")
        unknown = sorted(set(data) - set(_FIELDS))
        if unknown and not ignore_unknown:
            raise ValueError(f"card has unknown keys {unknown}; known keys: {list(_FIELDS)}")
        missing = [key for key in ("name", "description") if key not in data]
        if missing:
            raise ValueError(f"card {data.get('name', '?')!r} lacks required keys {missing}")
        return cls(**{key: data[key] for key in _FIELDS if key in data})

    @classmethod
    def from_json_file(cls, path: str | Path, *, ignore_unknown: bool = False) -> ExpertCard:
        """Read a card.json; errors name the file."""
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            return cls.from_dict(data, ignore_unknown=ignore_unknown)
        except (ValueError, TypeError) as err:
            raise ValueError(f"{path}: {err}") from err


def check_cards(cards: Sequence[ExpertCard]) -> tuple[ExpertCard, ...]:
    """Validate a planner's card list: a non-empty sequence of ExpertCard with unique names."""
    if isinstance(cards, (str, bytes, Mapping)) or not isinstance(cards, Sequence):
        raise TypeError(f"cards must be a sequence of ExpertCard, got {type(cards).__name__}")
    cards = tuple(cards)
    if not cards:
        raise ValueError("cards is empty; pass at least one ExpertCard (see library_cards())")
    for card in cards:
        if not isinstance(card, ExpertCard):
            raise TypeError(f"cards must hold ExpertCard objects, got {type(card).__name__}")
    names = [card.name for card in cards]
    if len(set(names)) != len(names):
        raise ValueError(f"card names must be unique, got {names}")
    return cards
