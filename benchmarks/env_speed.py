"""Env throughput: HWM env steps/s against raw physics of the same model and Humanoid-v5.

For each task, with random and with zero actions, in one process and one thread:
- `env`: `gym.make(id)` stepped with a fixed action sequence (resets included);
- `raw`: the same model stepped with bare `mj_step(nstep=10)`, replaying the env's controls and
  reset states, so it does exactly the env's physics (the floor for any env on this model);
- `Humanoid-v5`: Gymnasium's humanoid stepped the same way, as an outside reference.
Each figure is the best of `--repeats` runs, so background load on the machine shows up less.

    python benchmarks/env_speed.py [--steps 3000] [--repeats 3] [--json out.json]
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

try:
    import threadpoolctl
except ImportError:  # pragma: no cover - optional
    threadpoolctl = None


def actions(n: int, dim: int, mode: str, seed: int = 0) -> np.ndarray:
    if mode == "zero":
        return np.zeros((n, dim), dtype=np.float32)
    return np.random.default_rng(seed).uniform(-1, 1, (n, dim)).astype(np.float32)


def time_env(env_id: str, acts: np.ndarray) -> tuple[float, list]:
    """Steps/s of the full Gymnasium env (resets included) and the states it reset to."""
    env = gym.make(env_id)
    env.reset(seed=0)
    data = env.unwrapped.data
    resets = [(-1, data.qpos.copy(), data.qvel.copy(), data.eq_active.copy())]
    start = time.perf_counter()
    for i, a in enumerate(acts):
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
            resets.append((i, data.qpos.copy(), data.qvel.copy(), data.eq_active.copy()))
    rate = len(acts) / (time.perf_counter() - start)
    env.close()
    return rate, resets


def time_raw(env_id: str, acts: np.ndarray, resets: list) -> float:
    """Steps/s of bare `mj_step(nstep=10)` replaying the env's trajectory: same controls, same
    reset states, so both do exactly the same physics."""
    env = gym.make(env_id)
    env.reset(seed=0)
    base = env.unwrapped
    model, data = base.model, base.data
    frame_skip = base.frame_skip
    if hasattr(base, "robot"):
        ctrls = np.array([base.robot.action_to_ctrl(a) for a in acts])
    else:
        ctrls = acts.astype(np.float64)
    reset_at = {i: (qpos, qvel, eq) for i, qpos, qvel, eq in resets}

    def restore(i: int) -> None:
        qpos, qvel, eq = reset_at[i]
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:], data.eq_active[:] = qpos, qvel, eq
        mujoco.mj_forward(model, data)

    restore(-1)
    start = time.perf_counter()
    for i in range(len(acts)):
        data.ctrl[:] = ctrls[i]
        mujoco.mj_step(model, data, nstep=frame_skip)
        if i in reset_at:
            restore(i)
    rate = len(acts) / (time.perf_counter() - start)
    env.close()
    return rate


def best(fn, repeats: int):
    results = [fn() for _ in range(repeats)]
    return max(results, key=lambda r: r[0] if isinstance(r, tuple) else r)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tasks", nargs="*", default=list(hwm_envs.ENV_IDS))
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    if threadpoolctl is not None:
        threadpoolctl.threadpool_limits(1)

    rows = []
    for mode in ("random", "zero"):
        ref_acts = actions(args.steps, 17, mode)
        ref_rate, _ = best(lambda a=ref_acts: time_env("Humanoid-v5", a), args.repeats)
        for env_id in args.tasks:
            acts = actions(args.steps, 19, mode)
            env_rate, resets = best(lambda a=acts, e=env_id: time_env(e, a), args.repeats)
            raw_rate = best(lambda a=acts, e=env_id, r=resets: time_raw(e, a, r), args.repeats)
            rows.append({"task": env_id, "actions": mode, "env_steps_per_s": round(env_rate),
                         "raw_physics_steps_per_s": round(raw_rate),
                         "humanoid_v5_steps_per_s": round(ref_rate),
                         "env_overhead_vs_raw": round(raw_rate / env_rate - 1, 3),
                         "speedup_vs_humanoid_v5": round(env_rate / ref_rate, 2)})

    print(f"# env speed ({platform.processor() or platform.machine()}, mujoco "
          f"{mujoco.__version__}, gymnasium {gym.__version__}, {args.steps} steps, best of "
          f"{args.repeats})")
    print("| task | actions | env steps/s | raw mj_step x10 /s | wrapper overhead | "
          "Humanoid-v5 steps/s | env / Humanoid-v5 |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['task']} | {r['actions']} | {r['env_steps_per_s']} | "
              f"{r['raw_physics_steps_per_s']} | {100 * r['env_overhead_vs_raw']:.0f}% | "
              f"{r['humanoid_v5_steps_per_s']} | {r['speedup_vs_humanoid_v5']:.2f}x |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
