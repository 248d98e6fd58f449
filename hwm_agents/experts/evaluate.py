"""The library's evaluation table: each expert on its own task and on the others.

An expert runs on another task when that env has its observation parts; an expert with a target
slot (reach's `goal_rel`) missing from the env is fed the env's first target part instead (the
door's `handle_rel`), which is how the hierarchical agent composes it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import hwm_envs
from hwm_agents.common.evaluation import run_episodes
from hwm_agents.experts.library import has_weights, library_cards, load_expert
from hwm_agents.experts.policy import ExpertPolicy

EVAL_SEED = 20_000


def bound_policy(
    expert: ExpertPolicy, env: gym.Env, target_slot: str | None
) -> Callable[[np.ndarray], np.ndarray] | None:
    """obs → action for `expert` on `env`, binding its target slot if needed; None if it cannot
    run there (a part is missing and no target can stand in for it)."""
    base = env.unwrapped
    layout = base.obs_layout
    if all(part in layout for part in expert.obs_parts):
        return lambda obs: expert.act(obs, layout)
    missing = [p for p in expert.obs_parts if p not in layout]
    stand_ins = list(getattr(base, "target_parts", {}).values())
    if missing != [target_slot] or not stand_ins:
        return None
    source = stand_ins[0]
    if layout[source].stop - layout[source].start != expert.part_sizes[target_slot]:
        return None

    def act(obs: np.ndarray) -> np.ndarray:
        parts = {p: obs[layout[p]] for p in expert.obs_parts if p in layout}
        parts[target_slot] = obs[layout[source]]
        return expert.act(parts)

    return act


def is_sub_skill(card: dict[str, Any]) -> bool:
    """Trained on its env under reweighted rewards or from a chained start (press, through): a
    piece of that env's task, so its return there is not the task's expert reference."""
    return bool(card.get("env_kwargs") or card.get("start_after"))


def evaluate_library(
    names: Sequence[str] | None = None,
    episodes: int = 10,
    tasks: Sequence[str] | None = None,
    seed: int = EVAL_SEED,
    video_dir: str | Path | None = None,
    own_task_only: bool = False,
) -> list[dict[str, Any]]:
    """Rows (expert, env_id, own_task, return mean/std, success rate, bar) for every expert
    with weights × every task in `tasks` (default: all) it can run on, or only its own."""
    cards = {card.name: card for card in library_cards()}
    names = list(names) if names is not None else sorted(cards)
    unknown = set(names) - set(cards)
    if unknown:
        raise KeyError(f"unknown experts {sorted(unknown)}; the library has {sorted(cards)}")
    env_ids = list(tasks) if tasks is not None else list(hwm_envs.ENV_IDS)
    rows = []
    for name in names:
        if not has_weights(name):
            continue
        expert = load_expert(name)
        for env_id in env_ids:
            if own_task_only and env_id != expert.meta["env_id"]:
                continue
            env = gym.make(env_id)
            act = bound_policy(expert, env, cards[name].target_slot)
            if act is None:
                continue
            result = run_episodes(env, act, episodes, seed)
            rows.append(
                {
                    "expert": name,
                    "env_id": env_id,
                    "own_task": env_id == expert.meta["env_id"] and not is_sub_skill(expert.meta),
                    **result.summary(),
                    "bar": env.unwrapped.success_bar,
                }
            )
            if video_dir is not None and env_id == expert.meta["env_id"]:
                from hwm_envs.wrappers import record_episode

                video_env = gym.make(env_id, render_mode="rgb_array")
                record_episode(video_env, Path(video_dir) / f"{name}.mp4", act, seed=seed)
                video_env.close()
            env.close()
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| expert | env | return (mean ± std) | success | bar | episode length |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        env = r["env_id"] + (" (own task)" if r["own_task"] else "")
        lines.append(
            f"| {r['expert']} | {env} | {r['return_mean']:.1f} ± {r['return_std']:.1f} "
            f"| {r['success_rate']:.0%} | {r['bar']:g} | {r['length_mean']:.0f} |"
        )
    return "\n".join(lines)


def record_evaluation(rows: list[dict[str, Any]], root: str | Path | None = None) -> None:
    """Write each expert's rows into its model card (`policy.json` meta "evaluation") and
    re-record those files in the manifest, so the card carries the table docs/experts.md shows.
    Every library file is checked against the manifest before anything is written: recording
    an evaluation blesses no other change, and a refusal leaves the library as it was."""
    from hwm_agents.common.checkpoint import load_checkpoint, save_checkpoint
    from hwm_agents.experts.library import (
        POLICY,
        library_files,
        library_root,
        verify_files,
        write_manifest,
    )

    root = Path(root) if root is not None else library_root()
    verify_files(root, library_files(root))
    names = sorted({row["expert"] for row in rows})
    policies = [
        f"{name}/{POLICY}{suffix}" for name in names for suffix in (".json", ".safetensors")
    ]
    for name in names:
        path = root / name / POLICY
        tensors, meta = load_checkpoint(path)
        meta["evaluation"] = {
            "seed": EVAL_SEED,
            "rows": [
                {k: v for k, v in row.items() if k != "expert"}
                for row in rows
                if row["expert"] == name
            ],
        }
        save_checkpoint(path, tensors, meta)
    write_manifest(root, files=policies)
