"""A leaderboard job's step-0 evaluation, without running the job: what an entry does before it
learns (for the MetaWorld entries: how much of the experts' composition survives TD-MPC2's
untrained planner). Same agent, seed, overrides and evaluation seeds as `hwm-zoo leaderboard`,
so the numbers equal the first row of the job's eval.csv; nothing is written.

    python tools/first_evaluation.py --preset door --entries metaworld metaworld_anchored
    python tools/first_evaluation.py --preset door --entries metaworld --set mpc_ref_coef=1
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

import hwm_envs  # noqa: F401
from hwm_agents.common.config import parse_overrides
from hwm_agents.registry import agent_class
from hwm_zoo.leaderboard import load_preset, plan_jobs
from hwm_zoo.train import EVAL_SEED


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="door")
    parser.add_argument("--entries", nargs="+", required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], help="key=value on every entry")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    extra = parse_overrides(args.set)
    jobs = plan_jobs(load_preset(args.preset), "/nonexistent")
    for entry in args.entries:
        chosen = [j for j in jobs if j.entry == entry and j.seed == args.seed]
        if not chosen:
            names = sorted({j.entry for j in jobs})
            raise SystemExit(f"no job for entry {entry!r}, seed {args.seed} in {names}")
        for job in chosen:
            started = time.time()
            agent = agent_class(job.agent)(
                gym.make(job.env_id), seed=job.seed, **{**job.overrides, **extra}
            )
            result = agent.evaluate(gym.make(job.env_id), job.eval_episodes, seed=EVAL_SEED)
            print(
                f"{job.key}{' ' + ' '.join(args.set) if args.set else ''}: return "
                f"{result.mean_return:.1f} ± {result.std_return:.1f}, lengths "
                f"{[int(n) for n in result.lengths]}, success {np.mean(result.successes):.0%} "
                f"({time.time() - started:.0f} s)",
                flush=True,
            )


if __name__ == "__main__":
    main()
