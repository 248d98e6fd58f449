"""What TD-MPC2's hand-derived Mish backward saves against PyTorch's CPU Mish kernels.

One process, one agent (HWM-Stand, 1M model, CPU planning, a buffer from a short seed phase):
rounds of `--updates` gradient updates alternate between PyTorch's `F.mish` (its `mish` and
`mish_backward` kernels) and this project's `_MishFunction`, so both see the same machine load;
the best round of each is reported, with their ratio. A kernel-level pair on the update's
hidden-layer shapes (forward + backward of one Mish) is timed the same way.

    python benchmarks/mish_backward.py [--updates 8] [--rounds 3] [--threads 1] [--out F]
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import gymnasium as gym
import torch
import torch.nn.functional as F

import hwm_agents.tdmpc2.world_model as world_model
import hwm_envs  # noqa: F401
from hwm_agents.common.provenance import provenance
from hwm_agents.tdmpc2 import TDMPC2

OURS = world_model._MishFunction.apply
KERNELS: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {"torch": F.mish, "ours": OURS}


def update_ms(agent: TDMPC2, mish: Callable, updates: int) -> float:
    world_model._MishFunction.apply = mish  # what `mish()` calls when a gradient is needed
    try:
        agent.update()  # warm-up
        start = time.perf_counter()
        for _ in range(updates):
            agent.update()
        return 1000 * (time.perf_counter() - start) / updates
    finally:
        world_model._MishFunction.apply = OURS


def kernel_ms(mish: Callable, shape: tuple[int, ...], repeats: int = 20) -> float:
    x = torch.randn(shape, requires_grad=True)
    grad = torch.ones(shape)
    mish(x).backward(grad)
    start = time.perf_counter()
    for _ in range(repeats):
        mish(x).backward(grad)
    return 1000 * (time.perf_counter() - start) / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=8, help="timed updates per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", help="write the result as JSON here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    agent = TDMPC2(
        gym.make("HWM-Stand-v0"),
        model_size="1M",
        planning="cpu",
        seed_steps=600,
        pretrain_updates=0,
        threads=args.threads,
    )
    agent.learn(600)
    cfg = agent.cfg
    rows = cfg.batch_size * (cfg.horizon + 1)
    shapes = {
        "mlp (B·(H+1), hidden)": (rows, cfg.mlp_dim),
        "Q ensemble (members, B·H, hidden)": (cfg.num_q, cfg.batch_size * cfg.horizon, cfg.mlp_dim),
    }
    updates: dict[str, list[float]] = {name: [] for name in KERNELS}
    kernels: dict[str, dict[str, list[float]]] = {s: {n: [] for n in KERNELS} for s in shapes}
    for _ in range(args.rounds):
        for name, mish in KERNELS.items():
            updates[name].append(update_ms(agent, mish, args.updates))
            for label, shape in shapes.items():
                kernels[label][name].append(kernel_ms(mish, shape))
    best = {name: min(values) for name, values in updates.items()}
    result = {
        "env": "HWM-Stand-v0",
        "model_size": "1M",
        "threads": args.threads,
        "batch": cfg.batch_size,
        "horizon": cfg.horizon,
        "update_ms": {name: round(v, 1) for name, v in best.items()},
        "update_ratio_ours_over_torch": round(best["ours"] / best["torch"], 3),
        "kernel_fwd_bwd_ms": {
            label: {name: round(min(v), 3) for name, v in by_name.items()}
            for label, by_name in kernels.items()
        },
        "all_rounds_update_ms": {
            name: [round(v, 1) for v in values] for name, values in updates.items()
        },
        "provenance": provenance(),
    }
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
