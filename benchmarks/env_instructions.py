"""Instructions per env step (valgrind callgrind): HWM env vs bare physics and Humanoid-v5.

Wall-clock speed on a shared 2-core VM moves by tens of percent from run to run; instruction
counts do not. This runs 300 zero-action steps under callgrind four ways — no steps (the
interpreter's start-up), bare `mj_step(nstep=10)` on the env's model, `env.step` of
`gym.make(id)`, and `env.step` of Gymnasium's `Humanoid-v5` — and reports instructions per step
of each, the env's share over its physics, and Humanoid-v5's count over the env's.

    python benchmarks/env_instructions.py [--task HWM-Walk-v0] [--steps 300]   # needs valgrind
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile


def workload(mode: str, env_id: str, steps: int) -> None:
    import gymnasium as gym
    import mujoco
    import numpy as np

    import hwm_envs  # noqa: F401

    env = gym.make("Humanoid-v5" if mode == "reference" else env_id)
    env.reset(seed=0)
    base = env.unwrapped
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(20):  # warm up: first-call costs are not what we measure
        env.step(action)
    if mode in ("env", "reference"):
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
    elif mode == "raw":
        ctrl = base.robot.action_to_ctrl(action)
        for _ in range(steps):
            base.data.ctrl[:] = ctrl
            mujoco.mj_step(base.model, base.data, nstep=base.frame_skip)


def count(mode: str, env_id: str, steps: int) -> int:
    with tempfile.NamedTemporaryFile(suffix=".callgrind") as out:
        result = subprocess.run(
            [
                "valgrind",
                "--tool=callgrind",
                f"--callgrind-out-file={out.name}",
                sys.executable,
                __file__,
                "--workload",
                mode,
                "--task",
                env_id,
                "--steps",
                str(steps),
            ],
            capture_output=True,
            text=True,
            check=True,
            env={**os.environ, "PYTHONHASHSEED": "0", "OMP_NUM_THREADS": "1"},
        )
    match = re.search(r"Collected : (\d+)", result.stderr)
    if match is None:
        raise RuntimeError(f"no instruction count in valgrind's output:\n{result.stderr[-2000:]}")
    return int(match.group(1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="HWM-Walk-v0")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument(
        "--workload", choices=["none", "raw", "env", "reference"], help=argparse.SUPPRESS
    )
    args = parser.parse_args()
    if args.workload:
        workload(args.workload, args.task, args.steps)
        return
    if shutil.which("valgrind") is None:
        sys.exit("valgrind is not installed (apt install valgrind)")
    base, raw, env, ref = (
        count(m, args.task, args.steps) for m in ("none", "raw", "env", "reference")
    )
    per_raw, per_env, per_ref = ((n - base) / args.steps for n in (raw, env, ref))
    print(
        f"{args.task}, zero actions, {args.steps} steps: bare physics {per_raw / 1e6:.3f} M "
        f"instructions/step, env {per_env / 1e6:.3f} M (env over physics "
        f"{100 * (per_env / per_raw - 1):+.1f}%); Humanoid-v5 env {per_ref / 1e6:.3f} M "
        f"({per_ref / per_env:.2f}x the HWM env's)"
    )


if __name__ == "__main__":
    main()
