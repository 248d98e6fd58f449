"""The plan alone (a = Σ wᵢπᵢ(s), no learning) across planner temperatures and fusions.

The MetaWorld agent's guidance starts from the experts composed by the semantic weights. How good
that composition is depends on how sharp w is (the softmax τ over the planner's scores) and on
how the experts' actions are mixed (linear, or the precision-weighted product of their
Gaussians). This measures `PlanPolicy` on each task's env for every combination, on the
leaderboard's evaluation seeds, and prints a markdown table; `--json` keeps the rows.

    python tools/plan_alone.py --tasks stand walk door --temperatures 0.3 0.05 \
        --fusions linear precision --episodes 10 --json zoo/results/plan_alone.json

`--seed` moves the episodes off the leaderboard's evaluation seeds (the default), on which τ 0.05
was chosen: `--tasks door --temperatures 0.05 --fusions linear --episodes 30 --seed 7000000`
measures the door's plan on seeds nothing was tuned on.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym

import hwm_envs
from hwm_agents.common.provenance import provenance
from hwm_agents.hierarchical import MetaWorldConfig, PlanPolicy
from hwm_zoo.train import EVAL_SEED

ENV_OF = {task: env_id for env_id, (task, _) in hwm_envs.ENV_IDS.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--tasks", nargs="+", default=["stand", "walk", "door"], choices=sorted(ENV_OF)
    )
    parser.add_argument("--temperatures", nargs="+", type=float, default=[0.3, 0.05])
    parser.add_argument(
        "--fusions", nargs="+", default=["linear", "precision"], choices=["linear", "precision"]
    )
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument(
        "--seed",
        type=int,
        default=EVAL_SEED,
        help=f"first episode's seed (default: the leaderboard's evaluation seed, {EVAL_SEED})",
    )
    parser.add_argument("--json", type=Path, help="also write the rows (with provenance) here")
    args = parser.parse_args()
    if args.episodes < 1 or any(t <= 0 for t in args.temperatures) or args.seed < 0:
        parser.error("--episodes must be >= 1, every temperature > 0 and --seed >= 0")
    print("| task | τ | fusion | return ± std | length | success | plan | first step's w |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    for task in args.tasks:
        for tau in args.temperatures:
            for fusion in args.fusions:
                started = time.time()
                config = MetaWorldConfig(planner_temperature=tau, fusion=fusion)
                policy = PlanPolicy(gym.make(ENV_OF[task]), config)
                result = policy.evaluate(args.episodes, seed=args.seed).summary()
                rows.append(
                    {
                        "task": task,
                        "temperature": tau,
                        "fusion": fusion,
                        **result,
                        "steps": policy.describe()["steps"],
                        "first_step_weights": policy.plan.steps[0].weights,
                        "wall_s": round(time.time() - started, 1),
                    }
                )
                print(_line(rows[-1]), flush=True)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                {"seed": args.seed, "episodes": args.episodes, "rows": rows, **provenance()},
                indent=1,
            )
            + "\n"
        )


def _line(row: dict) -> str:
    weights = " ".join(f"{k} {v:.2f}" for k, v in row["first_step_weights"].items() if v >= 0.01)
    return (
        f"| {row['task']} | {row['temperature']:g} | {row['fusion']} | "
        f"{row['return_mean']:.1f} ± {row['return_std']:.1f} | {row['length_mean']:.0f} | "
        f"{row['success_rate']:.0%} | {row['steps']} | {weights} |"
    )


if __name__ == "__main__":
    main()
