"""Env throughput: HWM env steps/s against raw physics of the same model and Humanoid-v5.

For each task, with random and with zero actions, in one process and one thread, three things
are stepped in lockstep, one step of each in turn, so that load from elsewhere on the machine
hits all three alike:
- `env`: `gym.make(id)` (the wrappers a user gets), resets included;
- `raw`: bare `mj_step(nstep=10)` on a second `MjData` of the same model, fed the env's controls
  and re-synchronised to the env's state at each reset, so it does exactly the env's physics
  (the floor for any env on this model);
- `Humanoid-v5`: Gymnasium's humanoid (5 substeps per step to our 10), the outside reference.

    python benchmarks/env_speed.py [--steps 5000] [--tasks HWM-Walk-v0 ...] [--json out.json]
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


def lockstep(env_id: str, mode: str, steps: int, seed: int = 0) -> dict[str, float]:
    """Seconds spent in `steps` steps of the env, of raw physics, and of Humanoid-v5."""
    env, ref = gym.make(env_id), gym.make("Humanoid-v5")
    env.reset(seed=seed)
    ref.reset(seed=seed)
    base = env.unwrapped
    model, raw = base.model, mujoco.MjData(base.model)
    mujoco.mj_copyData(raw, model, base.data)
    rng = np.random.default_rng(seed)
    if mode == "random":
        acts = rng.uniform(-1, 1, (steps, 19)).astype(np.float32)
        ref_acts = rng.uniform(-0.4, 0.4, (steps, 17)).astype(np.float32)
    else:
        acts, ref_acts = np.zeros((steps, 19), np.float32), np.zeros((steps, 17), np.float32)
    ctrls = np.array([base.robot.action_to_ctrl(a) for a in acts])
    clock = time.perf_counter
    t_env = t_raw = t_ref = 0.0
    for i in range(steps):
        start = clock()
        _, _, terminated, truncated, _ = env.step(acts[i])
        if terminated or truncated:
            env.reset()
        t_env += clock() - start

        start = clock()
        raw.ctrl[:] = ctrls[i]
        mujoco.mj_step(model, raw, nstep=base.frame_skip)
        t_raw += clock() - start
        if terminated or truncated:  # outside the clock: re-sync to the env's reset state
            mujoco.mj_copyData(raw, model, base.data)

        start = clock()
        _, _, ref_terminated, ref_truncated, _ = ref.step(ref_acts[i])
        if ref_terminated or ref_truncated:
            ref.reset()
        t_ref += clock() - start
    env.close()
    ref.close()
    return {"env": t_env, "raw": t_raw, "ref": t_ref}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--tasks", nargs="*", default=list(hwm_envs.ENV_IDS))
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    if args.steps <= 0:
        parser.error("--steps must be positive")
    try:
        import threadpoolctl

        threadpoolctl.threadpool_limits(1)
    except ImportError:
        pass

    rows = []
    for mode in ("random", "zero"):
        for env_id in args.tasks:
            t = lockstep(env_id, mode, args.steps)
            env_rate, raw_rate, ref_rate = (args.steps / t[k] for k in ("env", "raw", "ref"))
            rows.append({"task": env_id, "actions": mode, "env_steps_per_s": round(env_rate),
                         "raw_physics_steps_per_s": round(raw_rate),
                         "humanoid_v5_steps_per_s": round(ref_rate),
                         "env_overhead_vs_raw": round(t["env"] / t["raw"] - 1, 3),
                         "env_vs_humanoid_v5": round(env_rate / ref_rate, 2)})

    print(f"# env speed: {platform.machine()}, {os.cpu_count()} cores, mujoco "
          f"{mujoco.__version__}, gymnasium {gym.__version__}, {args.steps} lockstep steps")
    print("| task | actions | env steps/s | raw mj_step x10 /s | env cost over raw | "
          "Humanoid-v5 steps/s | env / Humanoid-v5 |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['task']} | {r['actions']} | {r['env_steps_per_s']} | "
              f"{r['raw_physics_steps_per_s']} | {100 * r['env_overhead_vs_raw']:+.0f}% | "
              f"{r['humanoid_v5_steps_per_s']} | {r['env_vs_humanoid_v5']:.2f}x |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
