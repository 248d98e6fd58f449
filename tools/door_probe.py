"""What one shipped expert does to the door on HWM-Door, with no learning: how far it turns
the lever, swings the door and gets through, and when it falls.

The MetaWorld agent composes experts; this asks what the pieces can do before any composition.
Two questions it answers:
- `--expert reach --goal-offset DX,DY,DZ`: the reach expert fed the handle (`goal_rel` ←
  `handle_rel` + offset, in the heading frame; e.g. 0.15,0,-0.05 aims past and below the grip to
  press the lever). Does the hand press the lever past the latch angle?
- `--expert walk --unlatched`: the walk expert with the latch held open all episode (as if a
  press skill had worked). Does walking into the door push it open and carry the robot through?
- `--then walk [--when passed_door]`: hand over to a second expert once a door predicate first
  holds (a two-step plan, scripted): can the robot go on after bursting through?

    python tools/door_probe.py --expert run --unlatched [--then walk] [--episodes 3] [--json]
    python tools/door_probe.py --policy runs/experts/press/best   # a trained, unpublished one

Prints one line per episode (return, length, peak door and handle angles, closest hand-grip
distance, steps each predicate held) and their mean; `--json` prints the same as JSON.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import gymnasium as gym
import numpy as np

import hwm_envs  # noqa: F401
from hwm_agents.common.checkpoint import CheckpointError, load_checkpoint
from hwm_agents.experts import library_cards, load_expert
from hwm_agents.experts.library import check_compatible
from hwm_agents.experts.policy import ExpertPolicy

SEED = 40_000  # episodes never share seeds with training or the leaderboard's evaluation


def offset(text: str) -> np.ndarray:
    """argparse type: 'DX,DY,DZ' in metres."""
    try:
        values = np.array([float(v) for v in text.split(",")], dtype=np.float32)
    except ValueError:
        values = np.empty(0)
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"expected three finite numbers DX,DY,DZ, got {text!r}")
    return values


def hold_latch_open(env: gym.Env) -> None:
    """Replace the door's latch logic so the bolt stays retracted whatever the lever does."""
    task, data = env.unwrapped.task, env.unwrapped.data

    def before_step(model: Any, data: Any) -> None:
        data.eq_active[task._latch] = 0

    task.before_step = before_step
    data.eq_active[task._latch] = 0


def episode(
    env: gym.Env,
    expert: Any,
    seed: int,
    steps: int,
    goal_offset: np.ndarray | None,
    unlatched: bool,
    *,
    then: Any = None,
    when: str = "passed_door",
) -> dict[str, Any]:
    env.unwrapped.task.__dict__.pop("before_step", None)  # the door's own latch logic again
    obs, _ = env.reset(seed=seed)
    if unlatched:
        hold_latch_open(env)
    base, task = env.unwrapped, env.unwrapped.task
    layout = base.obs_layout
    total, length, door, handle, nearest = 0.0, 0, 0.0, 0.0, np.inf
    held: dict[str, int] = {}
    switched_at = None
    for _ in range(steps):
        if then is not None and switched_at is None and base.predicates()[when]:
            expert, switched_at = then, length
        parts = {part: obs[layout[part]] for part in layout}
        if goal_offset is not None:
            parts["goal_rel"] = parts["handle_rel"] + goal_offset
        obs, reward, terminated, truncated, _ = env.step(expert.act(parts))
        total, length = total + float(reward), length + 1
        door = max(door, task.door_angle(base.data))
        handle = max(handle, task.handle_angle(base.data))
        nearest = min(nearest, float(np.linalg.norm(obs[layout["handle_rel"]])))
        for name, value in base.predicates().items():
            held[name] = held.get(name, 0) + int(value)
        if terminated or truncated:
            break
    return {
        "seed": seed,
        "return": round(total, 1),
        "length": length,
        "max_door_angle": round(door, 3),
        "max_handle_angle": round(handle, 3),
        "closest_left_hand_m": round(nearest, 3),
        "steps_held": held,
        **({} if then is None else {"switched_at": switched_at}),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    names = sorted(card.name for card in library_cards())
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--expert", choices=names)
    which.add_argument("--policy", help="an expert checkpoint outside the library (PATH.json)")
    parser.add_argument(
        "--goal-offset",
        type=offset,
        metavar="DX,DY,DZ",
        help="feed the expert goal_rel = handle_rel + this (reach only)",
    )
    parser.add_argument("--unlatched", action="store_true", help="hold the latch open")
    parser.add_argument("--then", choices=names, help="the expert to hand over to")
    predicates = ("near_handle", "handle_turned", "door_ajar", "door_open", "passed_door")
    parser.add_argument(
        "--when",
        choices=predicates,
        default="passed_door",
        help="hand over when this first holds (default passed_door)",
    )
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--steps", type=int, default=1000, help="at most this many per episode")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.steps < 1:
        parser.error("--episodes and --steps must be >= 1")
    env = gym.make("HWM-Door-v0")
    if args.policy:  # verified against its sha256, never unpickled
        try:
            tensors, card = load_checkpoint(args.policy)
            check_compatible(card, env.unwrapped.obs_layout)
        except (CheckpointError, KeyError, ValueError) as error:
            parser.error(f"--policy {args.policy}: {error}")
        expert = ExpertPolicy.from_tensors(card.get("name", "policy"), tensors, card)
    else:
        expert = load_expert(args.expert)
    then = None if args.then is None else load_expert(args.then)
    if then is not None and "goal_rel" in then.obs_parts:
        parser.error("--then takes an expert that reads no goal (not reach)")
    if args.goal_offset is not None and "goal_rel" not in expert.obs_parts:
        parser.error(f"--goal-offset needs an expert that reads goal_rel; {expert.name} does not")
    rows = [
        episode(
            env,
            expert,
            SEED + k,
            args.steps,
            args.goal_offset,
            args.unlatched,
            then=then,
            when=args.when,
        )
        for k in range(args.episodes)
    ]
    env.close()
    mean = {
        key: round(float(np.mean([row[key] for row in rows])), 3)
        for key in ("return", "length", "max_door_angle", "max_handle_angle", "closest_left_hand_m")
    }
    setting = {
        "expert": args.expert or args.policy,
        "unlatched": args.unlatched,
        **({} if then is None else {"then": args.then, "when": args.when}),
        "goal_offset": None if args.goal_offset is None else args.goal_offset.tolist(),
        "episodes": args.episodes,
        "steps": args.steps,
    }
    if args.json:
        print(json.dumps({**setting, "episodes_detail": rows, "mean": mean}))
        return 0
    print(json.dumps(setting))
    for row in rows:
        print(json.dumps(row))
    print("mean", json.dumps(mean))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
