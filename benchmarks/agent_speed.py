"""TD-MPC2 training speed on HWM-Walk: planning and update cost against the machine's GEMM rate.

TD-MPC2: for each model size (1M, 5M), precision (fp32, bf16 autocast) and planning setting (the
faithful 512 samples × 6 iterations, and the `cpu` preset), it measures in one process:
- planning ms per env step (`agent.plan`), update ms per env step (`agent.update`, UTD 1), and
  env steps/s in training = 1 / (plan + update + env step);
- the matmul FLOPs per step, counted from the architecture (every Linear of every network call
  the planner and the update make; backward counted as the two GEMMs of each weight-gradient
  layer, one for input-only gradients);
- the machine's GEMM rate for exactly those shapes and dtype, measured in the same run by
  timing plain `torch.mm` over the same list of shapes;
- the achieved fraction of that roofline = (FLOPs / measured time) / GEMM rate.

DreamerV3-lite (`--agents dreamerv3`, on by default): env steps/s in training at the preset's
default train_ratio, ms per update and the fraction of the same roofline, by
`dreamer_speed.measure` (its docstring says how the update's GEMMs are counted).

    python benchmarks/agent_speed.py [--agents tdmpc2 dreamerv3] [--steps 5] [--threads 2]
        [--dreamer-preset small] [--dreamer-steps 64] [--out benchmarks/results/...]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter

import gymnasium as gym
import numpy as np
import torch

import hwm_envs  # noqa: F401
from hwm_agents.common.provenance import provenance
from hwm_agents.tdmpc2 import TDMPC2

from dreamer_speed import measure as measure_dreamer
from roofline import Shape, flops, gemm_seconds


def _mlp(rows: int, dims: list[int]) -> list[Shape]:
    return [(rows, dims[i], dims[i + 1]) for i in range(len(dims) - 1)]


def planning_shapes(agent: TDMPC2) -> Counter[Shape]:
    """Every Linear call of one `plan()` (encoder, policy trajectories, MPPI iterations)."""
    c, m = agent.cfg, agent.model
    obs, a, lat, hid, bins = agent.obs_dim, agent.action_dim, c.latent_dim, c.mlp_dim, c.num_bins
    enc = [obs, *[c.enc_dim] * (c.num_enc_layers - 1), lat]
    dyn, rew, q = [lat + a, hid, hid, lat], [lat + a, hid, hid, bins], [lat + a, hid, hid, bins]
    pi, term = [lat, hid, hid, 2 * a], [lat, hid, hid, 1]
    shapes: Counter[Shape] = Counter(_mlp(1, enc))
    n, p, h = c.num_samples, c.num_pi_trajs, c.horizon
    if p:
        for _ in range(h):
            shapes.update(_mlp(p, pi))
        for _ in range(h - 1):
            shapes.update(_mlp(p, dyn))
    for _ in range(c.iterations):
        for _ in range(h):
            shapes.update(_mlp(n, rew) + _mlp(n, dyn) + (_mlp(n, term) if m.termination else []))
        shapes.update(_mlp(n, pi) + 2 * _mlp(n, q))
    return shapes


def update_shapes(agent: TDMPC2) -> Counter[Shape]:
    """Every GEMM of one `update()`: forward calls plus their backward GEMMs."""
    c, m = agent.cfg, agent.model
    obs, a, lat, hid, bins = agent.obs_dim, agent.action_dim, c.latent_dim, c.mlp_dim, c.num_bins
    b, h = c.batch_size, c.horizon
    enc = [obs, *[c.enc_dim] * (c.num_enc_layers - 1), lat]
    dyn, rew, q = [lat + a, hid, hid, lat], [lat + a, hid, hid, bins], [lat + a, hid, hid, bins]
    pi, term = [lat, hid, hid, 2 * a], [lat, hid, hid, 1]

    def fwd(rows: int, dims: list[int], k: int = 1) -> list[Shape]:
        return _mlp(rows, dims) * k

    def with_grad(shapes: list[Shape], weights: bool = True) -> list[Shape]:
        out = list(shapes)
        for rows, k_in, n_out in shapes:
            out.append((rows, n_out, k_in))  # dX = dY Wᵀ
            if weights:
                out.append((k_in, rows, n_out))  # dW = Xᵀ dY
        return out

    shapes: Counter[Shape] = Counter()
    # TD targets (no grad): encode next obs, policy, 2 target Q members
    shapes.update(fwd(h * b, enc) + fwd(h * b, pi) + fwd(h * b, q, 2))
    # world model forward + backward
    model = fwd(b, enc) + fwd(h * b, dyn) + fwd(h * b, rew) + fwd(h * b, q, c.num_q)
    if m.termination is not None:
        model += fwd(h * b, term)
    shapes.update(with_grad(model))
    # policy: π with weight grads; 2 detached Q members pass gradients to their input only
    shapes.update(with_grad(fwd((h + 1) * b, pi)) + with_grad(fwd((h + 1) * b, q, 2), False))
    return shapes


def measure(size: str, planning: str, bf16: bool, steps: int, seed_rows: int) -> dict:
    env = gym.make("HWM-Walk-v0")
    agent = TDMPC2(env, model_size=size, planning=planning, bf16=bf16, device="cpu", seed=0)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    agent.buffer.start_episode(obs)
    for _ in range(seed_rows):  # random data so updates have something to sample
        a = rng.uniform(-1, 1, agent.action_dim).astype(np.float32)
        obs, r, term, trunc, _ = env.step(a)
        agent.buffer.add(a, r, term, obs)
        if term or trunc:
            agent.buffer.end_episode()
            obs, _ = env.reset()
            agent.buffer.start_episode(obs)
    x = torch.as_tensor(obs)
    agent.plan(x)
    agent.update()  # warm-up
    plan_s = update_s = env_s = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        action = agent.plan(x)
        t1 = time.perf_counter()
        obs, *_ = env.step(agent.rescaler.to_env(action.numpy()))
        t2 = time.perf_counter()
        agent.update()
        t3 = time.perf_counter()
        x = torch.as_tensor(obs)
        plan_s, env_s, update_s = plan_s + t1 - t0, env_s + t2 - t1, update_s + t3 - t2
    plan_s, env_s, update_s = plan_s / steps, env_s / steps, update_s / steps
    dtype = torch.bfloat16 if bf16 else torch.float32
    p_shapes, u_shapes = planning_shapes(agent), update_shapes(agent)
    p_flops, u_flops = flops(p_shapes), flops(u_shapes)
    p_gemm, u_gemm = gemm_seconds(p_shapes, dtype), gemm_seconds(u_shapes, dtype)
    total = plan_s + update_s + env_s
    return {
        "model": size,
        "planning": planning,
        "precision": "bf16" if bf16 else "fp32",
        "samples": agent.cfg.num_samples,
        "iterations": agent.cfg.iterations,
        "params_M": round(sum(p.numel() for p in agent.model.parameters()) / 1e6, 2),
        "plan_ms": round(plan_s * 1e3, 1),
        "update_ms": round(update_s * 1e3, 1),
        "env_ms": round(env_s * 1e3, 2),
        "steps_per_s": round(1 / total, 2),
        "plan_gflop": round(p_flops / 1e9, 2),
        "update_gflop": round(u_flops / 1e9, 2),
        "gemm_gflops": round((p_flops + u_flops) / (p_gemm + u_gemm) / 1e9, 1),
        "achieved_gflops": round((p_flops + u_flops) / (plan_s + update_s) / 1e9, 1),
        "plan_roofline": round(p_gemm / plan_s, 3),
        "update_roofline": round(u_gemm / update_s, 3),
        "roofline": round((p_gemm + u_gemm) / (plan_s + update_s), 3),
    }


COLUMNS = (
    "model",
    "planning",
    "precision",
    "plan_ms",
    "update_ms",
    "steps_per_s",
    "plan_gflop",
    "update_gflop",
    "achieved_gflops",
    "gemm_gflops",
    "plan_roofline",
    "update_roofline",
    "roofline",
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--agents", nargs="+", default=["tdmpc2", "dreamerv3"], choices=["tdmpc2", "dreamerv3"]
    )
    parser.add_argument("--steps", type=int, default=5, help="timed TD-MPC2 steps per setting")
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--sizes", nargs="+", default=["1M", "5M"])
    parser.add_argument("--planning", nargs="+", default=["faithful", "cpu"])
    parser.add_argument(
        "--precision", nargs="+", default=["fp32", "bf16"], choices=["fp32", "bf16"]
    )
    parser.add_argument("--dreamer-preset", default="small", choices=["tiny", "small", "medium"])
    parser.add_argument(
        "--dreamer-steps",
        type=int,
        default=64,
        help="timed DreamerV3-lite training env steps (after its random prefill)",
    )
    parser.add_argument("--dreamer-updates", type=int, default=5, help="timed bare updates")
    parser.add_argument("--out", help="write the rows and provenance as JSON here")
    args = parser.parse_args()
    for name in ("steps", "threads", "dreamer_steps", "dreamer_updates"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1")
    torch.set_num_threads(args.threads)
    report: dict = {"threads": args.threads, "steps": args.steps}
    if "tdmpc2" in args.agents:
        rows = report["rows"] = []
        print(" | ".join(COLUMNS))
        for size in args.sizes:
            for planning in args.planning:
                for precision in args.precision:
                    row = measure(size, planning, precision == "bf16", args.steps, 600)
                    rows.append(row)
                    print(" | ".join(str(row[c]) for c in COLUMNS), flush=True)
    if "dreamerv3" in args.agents:
        for precision in args.precision:
            dreamer = measure_dreamer(
                args.dreamer_preset,
                steps=args.dreamer_steps,
                updates=args.dreamer_updates,
                threads=args.threads,
                bf16=precision == "bf16",
            )
            report.setdefault("dreamerv3", []).append(dreamer)
            print(
                f"DreamerV3-lite {args.dreamer_preset} {precision}: "
                f"{dreamer['train_env_steps_per_s']:.2f} env steps/s in training, "
                f"{dreamer['update_ms']:.0f} ms per update, "
                f"{dreamer['gflop_per_update']:.1f} GFLOP per update, "
                f"{100 * dreamer['matmul_efficiency']:.0f}% of the GEMM roofline",
                flush=True,
            )
    if args.out:
        with open(args.out, "w") as f:
            json.dump({**report, **provenance()}, f, indent=1)


if __name__ == "__main__":
    main()
