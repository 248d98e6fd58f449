"""The table's reference columns: the pretrained experts, and the plan alone (Σ wᵢπᵢ).

The expert column is each task's own expert as `hwm-zoo experts --record` measured it, read from
the experts' model cards (checked against the library's manifest).

"Plan alone" is `hwm_agents.hierarchical.PlanPolicy` under the `ours` entry's settings for the
task (its planner, τ, experts, fusion, replanning): the frozen experts composed by the semantic
weights, with no gate and no TD-MPC2. It is what the MetaWorld agent's guidance starts from, so
the agent's column can be read against it. It costs evaluation episodes only, so the leaderboard
measures it itself, on the agents' evaluation seeds, and keeps it in
`<out>/plan_alone/<task>.json` with what it was computed from; a changed expert, setting or
episode count recomputes it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hwm_zoo.leaderboard.config import ENV_ID_OF, Preset, job_overrides, load_entry

PLAN_EPISODES = 10
PLAN_KEYS = (
    "planner",
    "planner_temperature",
    "planner_base_url",
    "planner_model",
    "instruction",
    "experts",
    "replan",
    "stall_steps",
    "fusion",
)
"""The MetaWorld settings the plan alone depends on (the rest configure TD-MPC2 and the gate)."""


def expert_reference() -> dict[str, dict[str, Any]]:
    """The pretrained experts' recorded own-task evaluations, by task."""
    from hwm_agents.experts.library import expert_card, has_weights, library_cards, library_root

    root = library_root()
    rows = {}
    for name in sorted(card.name for card in library_cards(root)):
        if not has_weights(name, root):
            continue
        meta = expert_card(name, root)
        for row in meta.get("evaluation", {}).get("rows", []):
            task = next((t for t, e in ENV_ID_OF.items() if e == row["env_id"]), None)
            if not row.get("own_task") or task is None:
                continue
            rows[task] = {
                "entry": "expert",
                "expert": name,
                "task": task,
                "return_mean": row["return_mean"],
                "return_std": row["return_std"],
                "success_rate": row["success_rate"],
                "episodes": row["episodes"],
                "training_steps": meta.get("training", {}).get("steps"),
            }
    return rows


def plan_reference_path(out: str | Path, task: str) -> Path:
    return Path(out) / "plan_alone" / f"{task}.json"


def evaluate_plan_references(
    preset: Preset,
    out: str | Path,
    *,
    episodes: int = PLAN_EPISODES,
    log: Callable[[str], Any] = print,
) -> dict[str, dict[str, Any]]:
    """Measure (or reuse) the plan alone on each of the preset's tasks; returns the rows."""
    if not _shows_plan(preset):
        return {}
    import gymnasium as gym

    from hwm_agents.common.checkpoint import atomic_write_text
    from hwm_agents.common.config import from_dict, to_dict
    from hwm_agents.hierarchical import MetaWorldConfig, PlanPolicy
    from hwm_agents.hierarchical.guide import expert_digest, select_experts
    from hwm_zoo.train import EVAL_SEED

    entry = load_entry(preset.ours_entry)
    rows = {}
    for task in preset.tasks:
        env_id = ENV_ID_OF[task]
        config = from_dict(MetaWorldConfig, job_overrides(preset, entry, task))
        env = gym.make(env_id)
        experts, _ = select_experts(env, config)  # cheap, unlike the planner: the cache key
        inputs = {
            "env_id": env_id,
            "entry": entry.name,
            "episodes": episodes,
            "seed": EVAL_SEED,
            "settings": {k: to_dict(config)[k] for k in PLAN_KEYS},
            "expert_digests": {e.name: expert_digest(e) for e in experts},
        }
        path = plan_reference_path(out, task)
        stored = json.loads(path.read_text()) if path.is_file() else None
        if stored is not None and stored.get("inputs") == inputs:
            rows[task] = stored
            env.close()
            continue
        log(
            f"[plan alone/{task}] {episodes} evaluation episodes of the {entry.name} plan "
            "without learning"
        )
        policy = PlanPolicy(env, config, library={e.name: e for e in experts})
        summary = policy.evaluate(episodes, seed=EVAL_SEED).summary()
        env.close()
        rows[task] = {
            "entry": "plan_alone",
            "task": task,
            "inputs": inputs,
            **summary,
            **policy.describe(),
        }
        atomic_write_text(path, json.dumps(rows[task], indent=1) + "\n")
    return rows


def _shows_plan(preset: Preset) -> bool:
    """The column exists when the preset asks for it and `ours` is a MetaWorld agent."""
    return bool(
        preset.reference_plan
        and preset.ours_entry
        and load_entry(preset.ours_entry).agent == "metaworld"
    )
