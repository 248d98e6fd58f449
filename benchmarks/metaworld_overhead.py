"""What the MetaWorld agent's skill-transfer layer costs on top of TD-MPC2, per training step.

Both agents get the same TD-MPC2 config (1M model, CPU planning) on HWM-Door and a buffer filled
by a short seed phase; then, alternating in one process so both see the same machine load, it
times env steps in training (acting: plan runner, experts, gate, fusion and MPPI with the expert
candidates; plus one update: TD-MPC2's, and for MetaWorld the guidance term and a gate step).
The result is the ratio MetaWorld / TD-MPC2 time per step, which is what a user pays.

    python benchmarks/metaworld_overhead.py [--steps 30] [--rounds 3] [--threads 2] [--out F]
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import torch

import hwm_envs  # noqa: F401
from hwm_agents.common.provenance import provenance
from hwm_agents.hierarchical import MetaWorldAgent
from hwm_agents.tdmpc2 import TDMPC2

CONFIG = {
    "model_size": "1M",
    "planning": "cpu",
    "seed_steps": 300,
    "pretrain_updates": 10,
    "lr": 1e-3,
    "discount": 0.99,
}


def seconds_per_step(agent: TDMPC2, steps: int) -> float:
    start = time.perf_counter()
    agent.learn(agent.num_timesteps + steps)
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30, help="timed env steps per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", help="write the result as JSON here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    agents = {
        "tdmpc2": TDMPC2(gym.make("HWM-Door-v0"), **CONFIG, threads=args.threads),
        "metaworld": MetaWorldAgent(
            gym.make("HWM-Door-v0"), **CONFIG, threads=args.threads, planner="embedding"
        ),
    }
    for agent in agents.values():
        agent.learn(CONFIG["seed_steps"] + 5)  # seed phase, pretraining, warm-up
    times: dict[str, list[float]] = {name: [] for name in agents}
    for _ in range(args.rounds):
        for name, agent in agents.items():
            times[name].append(seconds_per_step(agent, args.steps))
    best = {name: min(values) for name, values in times.items()}
    result = {
        "config": CONFIG,
        "env": "HWM-Door-v0",
        "threads": args.threads,
        "experts": list(agents["metaworld"].expert_names),
        "ms_per_step": {name: round(1000 * v, 2) for name, v in best.items()},
        "steps_per_s": {name: round(1 / v, 2) for name, v in best.items()},
        "overhead_ratio": round(best["metaworld"] / best["tdmpc2"], 3),
        "all_rounds_ms": {
            name: [round(1000 * v, 2) for v in values] for name, values in times.items()
        },
        **provenance(),
    }
    print(
        json.dumps(
            {k: result[k] for k in ("experts", "ms_per_step", "steps_per_s", "overhead_ratio")},
            indent=1,
        )
    )
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
