"""The expert library shipped in `hwm_zoo/experts/<name>/`.

Cards (the semantic fields a planner reads) load without torch and before any checkpoint exists,
so planning works on a fresh install.
"""

from __future__ import annotations

from importlib.resources import files

from hwm_agents.semantic.cards import ExpertCard

CARD_FILE = "card.json"


def library_cards() -> tuple[ExpertCard, ...]:
    """The shipped library's cards, one per `experts/<name>/card.json`, ordered by name.

    A card whose name differs from its folder is refused: the folder name is how the rest of the
    zoo (checkpoints, manifest) refers to an expert.
    """
    root = files("hwm_zoo") / "experts"
    if not root.is_dir():
        raise FileNotFoundError(f"the expert library folder {root} is missing; reinstall hwm")
    cards = []
    for folder in sorted(root.iterdir(), key=lambda entry: entry.name):
        card_file = folder / CARD_FILE
        if not (folder.is_dir() and card_file.is_file()):
            continue
        card = ExpertCard.from_json_file(str(card_file))
        if card.name != folder.name:
            raise ValueError(f"{card_file} names expert {card.name!r}; it must be {folder.name!r}")
        cards.append(card)
    if not cards:
        raise FileNotFoundError(f"no {CARD_FILE} under {root}; reinstall hwm")
    return tuple(cards)
