"""Natural-language instructions: one default and a paraphrase set per task.

The default is what `env.unwrapped.instruction` holds; `instruction_mode="paraphrase"` draws one
of the paraphrases per episode from the env's seeded RNG. Paraphrases say the same task in other
words, so a language-conditioned agent can be checked for robustness to wording.
"""

from __future__ import annotations

DEFAULT_INSTRUCTIONS: dict[str, str] = {
    "stand": "Stand still and keep your balance.",
    "walk": "Walk forward at a steady pace.",
    "run": "Run forward as fast as you can.",
    "reach": "Reach the target with your left hand.",
    "door": "Open the door and walk through it.",
}

PARAPHRASES: dict[str, tuple[str, ...]] = {
    "stand": (
        "Stand still and keep your balance.",
        "Stay upright without moving.",
        "Hold a steady standing pose.",
        "Keep standing where you are.",
        "Remain on your feet and do not walk away.",
        "Balance in place.",
    ),
    "walk": (
        "Walk forward at a steady pace.",
        "Walk straight ahead.",
        "Move forward at walking speed.",
        "Take steps forward, not too fast.",
        "Stroll ahead at about one meter per second.",
        "Go forward at a walk.",
    ),
    "run": (
        "Run forward as fast as you can.",
        "Sprint straight ahead.",
        "Move forward at full speed.",
        "Run ahead quickly.",
        "Dash forward.",
        "Go forward at a run.",
    ),
    "reach": (
        "Reach the target with your left hand.",
        "Touch the goal with your left hand.",
        "Move your left hand to the target point.",
        "Put your left hand on the marker.",
        "Stretch your left hand out to the goal.",
        "Bring your left hand to the target while staying upright.",
    ),
    "door": (
        "Open the door and walk through it.",
        "Walk to the door, push the handle down, then walk through.",
        "Press the door handle, push the door open and go through the doorway.",
        "Go through the door.",
        "Unlatch the door with the handle and pass through it.",
        "Approach the door, turn the handle, push it open and walk to the other side.",
    ),
}


def default_instruction(task: str) -> str:
    """The task's default instruction; raises KeyError naming the known tasks."""
    try:
        return DEFAULT_INSTRUCTIONS[task]
    except KeyError:
        raise KeyError(f"unknown task {task!r}; known: {sorted(DEFAULT_INSTRUCTIONS)}") from None
