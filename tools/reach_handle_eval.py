"""The reach expert on goals in the door handle's region (what the door feeds it as `goal_rel`).

HumanoidBench's reach draws goals anywhere in a 4 m × 4 m × 1.8 m box, so the own-task return
says little about the one use the MetaWorld agent makes of reach on the door: touching a point
0.3–0.85 m ahead at handle height. This evaluates the shipped expert (mean action, 10 seeded
episodes) on HWM-Reach with every goal drawn from that region (`MixedGoals(fraction=1)`):
the unshaped return, the steps within 5 cm (the +10 bonus) and the closest approach.

    python tools/reach_handle_eval.py [--episodes 10]
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import hwm_envs  # noqa: F401
from hwm_agents.experts import load_expert
from hwm_agents.experts.shaping import MixedGoals

SEED = 30_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    reach = load_expert("reach")
    env = MixedGoals(gym.make("HWM-Reach-v0"), 1.0)
    layout = env.unwrapped.obs_layout
    returns, close, nearest = [], [], []
    for k in range(args.episodes):
        obs, _ = env.reset(seed=SEED + k)
        total, within, best, done = 0.0, 0, np.inf, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(reach.act(obs, layout))
            distance = float(np.linalg.norm(obs[layout["goal_rel"]]))
            total, within, best = total + reward, within + (distance < 0.05), min(best, distance)
            done = terminated or truncated
        returns.append(total)
        close.append(within)
        nearest.append(best)
    print(
        json.dumps(
            {
                "episodes": args.episodes,
                "seeds_from": SEED,
                "return_mean": round(float(np.mean(returns)), 1),
                "return_std": round(float(np.std(returns)), 1),
                "steps_within_5cm_mean": float(np.mean(close)),
                "closest_approach_m_mean": round(float(np.mean(nearest)), 3),
            }
        )
    )


if __name__ == "__main__":
    main()
