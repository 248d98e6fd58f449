"""`make demo`: roll out every HWM task once, print a summary line each, write an mp4 each.

The policy holds the standing keyframe (action 0), so this shows the tasks and the robot, not a
trained agent: the robot cannot stand passively and falls within about two seconds.

    python -m hwm_envs.demo [--out videos] [--steps 150] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym

import hwm_envs
from hwm_envs.wrappers import record_episode


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="videos", help="folder for the mp4 files")
    parser.add_argument("--steps", type=int, default=150, help="max env steps per video")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.steps <= 0:
        parser.error("--steps must be positive")
    for env_id in hwm_envs.ENV_IDS:
        env = gym.make(env_id, render_mode="rgb_array", width=480, height=360)
        start = time.perf_counter()
        summary = record_episode(
            env, os.path.join(args.out, f"{env_id}.mp4"), max_steps=args.steps, seed=args.seed
        )
        base = env.unwrapped
        print(
            f"{env_id:14s} obs {base.observation_space.shape[0]:3d} "
            f"({', '.join(f'{k}:{v.stop - v.start}' for k, v in base.obs_layout.items())}) "
            f"| zero-action return {summary['return']:8.1f} over {summary['length']:4d} steps "
            f"(bar {base.success_bar:.0f}) | {summary['path']} "
            f'({time.perf_counter() - start:.1f}s) | "{base.instruction}"'
        )
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
