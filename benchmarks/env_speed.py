"""Env throughput: HWM env steps/s against raw physics of the same model and Humanoid-v5.

For each task, with random and with zero actions, in one process and one thread, three loops run
in alternating blocks of `--block` steps (so that slow drift and load from elsewhere on the
machine hit all three alike, while each loop runs hot, as a user's would):
- `env`: `gym.make(id)` (the wrappers a user gets), resets included;
- `raw`: bare `mj_step(nstep=10)` on a second `MjData` of the same model, replaying the env
  block's controls from the same start state and jumping to the env's reset states where it
  reset, so it does exactly the env's physics (the floor for any env on this model);
- `Humanoid-v5`: Gymnasium's humanoid (5 substeps per step to our 10), the outside reference.

    python benchmarks/env_speed.py [--steps 6000] [--block 500] [--tasks HWM-Walk-v0 ...]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym
import mujoco
import numpy as np

import hwm_envs


def blocks(env_id: str, mode: str, steps: int, block: int, seed: int = 0) -> dict[str, float]:
    """Seconds spent in `steps` steps of the env, of raw physics, and of Humanoid-v5."""
    env, ref = gym.make(env_id), gym.make("Humanoid-v5")
    env.reset(seed=seed)
    ref.reset(seed=seed)
    base = env.unwrapped
    model, data = base.model, base.data
    raw = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    if mode == "random":
        acts = rng.uniform(-1, 1, (steps, 19)).astype(np.float32)
        ref_acts = rng.uniform(-0.4, 0.4, (steps, 17)).astype(np.float32)
    else:
        acts, ref_acts = np.zeros((steps, 19), np.float32), np.zeros((steps, 17), np.float32)
    ctrls = np.array([base.robot.action_to_ctrl(a) for a in acts])
    clock = time.perf_counter
    spent = {"env": 0.0, "raw": 0.0, "ref": 0.0}
    for first in range(0, steps, block):
        last = min(first + block, steps)
        start_state = mujoco.MjData(model)
        mujoco.mj_copyData(start_state, model, data)
        resets: dict[int, mujoco.MjData] = {}
        start = clock()
        for i in range(first, last):
            _, _, terminated, truncated, _ = env.step(acts[i])
            if terminated or truncated:
                env.reset()
                resets[i] = copy = mujoco.MjData(model)
                mujoco.mj_copyData(copy, model, data)  # (copying is inside the env's clock)
        spent["env"] += clock() - start

        mujoco.mj_copyData(raw, model, start_state)
        start = clock()
        for i in range(first, last):
            raw.ctrl[:] = ctrls[i]
            mujoco.mj_step(model, raw, nstep=base.frame_skip)
            if i in resets:
                mujoco.mj_copyData(raw, model, resets[i])
        spent["raw"] += clock() - start

        start = clock()
        for i in range(first, last):
            _, _, terminated, truncated, _ = ref.step(ref_acts[i])
            if terminated or truncated:
                ref.reset()
        spent["ref"] += clock() - start
    env.close()
    ref.close()
    return spent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6000)
    parser.add_argument("--block", type=int, default=500)
    parser.add_argument("--tasks", nargs="*", default=list(hwm_envs.ENV_IDS))
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    if args.steps <= 0 or args.block <= 0:
        parser.error("--steps and --block must be positive")
    try:
        import threadpoolctl

        threadpoolctl.threadpool_limits(1)
    except ImportError:
        pass

    rows = []
    for mode in ("random", "zero"):
        for env_id in args.tasks:
            t = blocks(env_id, mode, args.steps, args.block)
            env_rate, raw_rate, ref_rate = (args.steps / t[k] for k in ("env", "raw", "ref"))
            rows.append(
                {
                    "task": env_id,
                    "actions": mode,
                    "env_steps_per_s": round(env_rate),
                    "raw_physics_steps_per_s": round(raw_rate),
                    "humanoid_v5_steps_per_s": round(ref_rate),
                    "env_overhead_vs_raw": round(t["env"] / t["raw"] - 1, 3),
                    "env_vs_humanoid_v5": round(env_rate / ref_rate, 2),
                }
            )

    print(
        f"# env speed: {platform.machine()}, {os.cpu_count()} cores, mujoco "
        f"{mujoco.__version__}, gymnasium {gym.__version__}, {args.steps} steps in blocks of "
        f"{args.block}"
    )
    print(
        "| task | actions | env steps/s | raw mj_step x10 /s | env cost over raw | "
        "Humanoid-v5 steps/s | env / Humanoid-v5 |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['task']} | {r['actions']} | {r['env_steps_per_s']} | "
            f"{r['raw_physics_steps_per_s']} | {100 * r['env_overhead_vs_raw']:+.0f}% | "
            f"{r['humanoid_v5_steps_per_s']} | {r['env_vs_humanoid_v5']:.2f}x |"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
