"""DreamerV3-lite training speed on HWM-Walk-v0: env steps/s, ms per update, matmul efficiency.

    python benchmarks/dreamer_speed.py [--preset small] [--steps 64] [--updates 5] [--out]

After a random prefill, `learn()` runs `--steps` more env steps at the preset's train_ratio
(env stepping, acting and updates together: the rate a user sees), then `--updates` bare
updates are timed. FLOPs per update are counted from the architecture as it runs: every
nn.Linear call of one update contributes 2·rows·in·out for its forward pass, plus as much again
for the input gradient and for the weight gradient wherever the backward pass computes them
(elementwise ops, LayerNorm and the GRU gates are not counted). The reference is the same
matmuls run bare (`roofline.gemm_seconds`: each recorded (rows, in, out) GEMM timed in this
process with torch.mm), so "matmul efficiency" = (time the update's GEMMs alone would take) /
(time of the update) — the share of the achievable matmul throughput for these shapes that the
update reaches.
`benchmarks/agent_speed.py` calls `measure` for its DreamerV3-lite rows.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import torch
from torch import nn

import hwm_envs  # noqa: F401  (registers the ids)
from hwm_agents.dreamer import DreamerV3

from roofline import flops, gemm_seconds

RESULTS = Path(__file__).parent / "results" / "dreamer_speed.json"


@contextlib.contextmanager
def count_matmuls(agent: DreamerV3) -> Iterator[Counter]:
    """Count (rows, in, out) → FLOPs (fwd + bwd) of every Linear call inside the block."""
    shapes: Counter = Counter()  # (rows, in, out) → number of forward-sized GEMMs
    phase = {"name": ""}
    trained = {"model": set(agent.model.modules()), "behavior": set(agent.actor.modules())}
    critic = set(agent.critic.modules())
    cont_head = set(agent.model.cont.modules())  # its imagined output is thresholded

    def hook(module: nn.Module, inputs: tuple[torch.Tensor, ...], output: torch.Tensor) -> None:
        x = inputs[0]
        key = (x.numel() // x.shape[-1], module.in_features, module.out_features)
        gemms = 1
        if (
            torch.is_grad_enabled()
            and output.requires_grad
            and not (phase["name"] == "behavior" and module in cont_head)
        ):
            gemms += int(x.requires_grad)  # grad w.r.t. the input
            if module in trained.get(phase["name"], ()) or (
                phase["name"] == "behavior" and module in critic and not x.requires_grad
            ):
                gemms += 1  # grad w.r.t. the weight (only for the module this phase trains)
        shapes[key] += gemms

    def wrap(name: str, method):
        def run(*args, **kwargs):
            phase["name"] = name
            try:
                return method(*args, **kwargs)
            finally:
                phase["name"] = ""

        return run

    modules = [
        m
        for net in (agent.model, agent.actor, agent.critic, agent.slow_critic)
        for m in net.modules()
        if isinstance(m, nn.Linear)
    ]
    handles = [m.register_forward_hook(hook) for m in modules]
    agent._world_model_loss = wrap("model", agent._world_model_loss)
    agent._behavior_losses = wrap("behavior", agent._behavior_losses)
    try:
        yield shapes
    finally:
        for handle in handles:
            handle.remove()
        del agent._world_model_loss, agent._behavior_losses  # back to the class methods


def measure(
    preset: str = "small",
    steps: int = 64,
    updates: int = 5,
    threads: int = 1,
    device: str = "cpu",
    bf16: bool = False,
) -> dict:
    """Train `steps` env steps after the random prefill, then time `updates` bare updates and
    the same update's GEMMs alone; returns the report (rates, ms, GFLOP, roofline fraction)."""
    torch.set_num_threads(threads)
    env = gym.make("HWM-Walk-v0")
    agent = DreamerV3(env, preset=preset, device=device, bf16=bf16, threads=threads)
    cfg = agent.cfg
    start = time.perf_counter()
    agent.learn(cfg.prefill_steps)
    prefill_s = time.perf_counter() - start

    updates_before = agent.num_updates
    start = time.perf_counter()
    agent.learn(cfg.prefill_steps + steps)
    train_s = time.perf_counter() - start
    train_updates = agent.num_updates - updates_before

    agent.update()  # warm
    times = []
    for _ in range(updates):
        start = time.perf_counter()
        agent.update()
        if agent.device.type == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - start)
    update_s = statistics.median(times)

    with count_matmuls(agent) as shapes:
        agent.update()
    total = flops(shapes)
    dtype = torch.bfloat16 if bf16 else torch.float32
    gemm_s = gemm_seconds(shapes, dtype) if agent.device.type == "cpu" else float("nan")

    params = sum(
        p.numel() for m in (agent.model, agent.actor, agent.critic) for p in m.parameters()
    )
    env.close()
    return {
        "env": "HWM-Walk-v0",
        "preset": cfg.preset,
        "config": {
            "deter": cfg.deter,
            "units": cfg.units,
            "latents": f"{cfg.stoch}x{cfg.classes}",
            "layers": cfg.layers,
            "batch": f"{cfg.batch_size}x{cfg.seq_len}",
            "imag_starts": cfg.imag_starts,
            "imag_horizon": cfg.imag_horizon,
            "train_ratio": cfg.train_ratio,
            "updates_per_env_step": agent.updates_per_step,
            "bf16": cfg.bf16,
        },
        "params_millions": params / 1e6,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
        f"device {agent.device}",
        "steps": steps,
        "prefill_env_steps_per_s": cfg.prefill_steps / prefill_s,
        "train_env_steps_per_s": steps / train_s,
        "train_updates": train_updates,
        "update_ms": 1000 * update_s,
        "update_ms_all": [1000 * t for t in times],
        "gflop_per_update": total / 1e9,
        "achieved_gflops": total / update_s / 1e9,
        "gemm_only_ms": 1000 * gemm_s,
        "gemm_gflops": total / gemm_s / 1e9 if gemm_s == gemm_s else float("nan"),
        "matmul_efficiency": gemm_s / update_s,
        "hours_per_100k_env_steps": 1e5 / (steps / train_s) / 3600,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--preset", default="small", choices=["tiny", "small", "medium"])
    parser.add_argument("--steps", type=int, default=64, help="timed training env steps")
    parser.add_argument("--updates", type=int, default=5, help="timed bare updates")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--bf16", action="store_true")
    parser.add_argument(
        "--out",
        nargs="?",
        const=RESULTS,
        type=Path,
        help="write the results as JSON (default: results/dreamer_speed.json)",
    )
    args = parser.parse_args(argv)
    for name in ("steps", "updates", "threads"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1")
    report = measure(args.preset, args.steps, args.updates, args.threads, args.device, args.bf16)
    cfg = report["config"]
    rows = [
        (
            "preset",
            f"{report['preset']} ({report['params_millions']:.2f}M params, deter {cfg['deter']}, "
            f"units {cfg['units']}, {cfg['latents']} latents)",
        ),
        (
            "train_ratio",
            f"{cfg['train_ratio']:g} ({cfg['updates_per_env_step']:.3g} updates / env step)",
        ),
        ("machine", report["machine"]),
        ("prefill (random) env steps/s", f"{report['prefill_env_steps_per_s']:.0f}"),
        (
            "training env steps/s",
            f"{report['train_env_steps_per_s']:.2f} "
            f"({report['train_updates']} updates in {args.steps} steps)",
        ),
        ("ms per update", f"{report['update_ms']:.0f} (median of {args.updates})"),
        ("GFLOP per update", f"{report['gflop_per_update']:.1f}"),
        ("achieved GFLOP/s", f"{report['achieved_gflops']:.1f}"),
        (
            "same GEMMs alone",
            f"{report['gemm_only_ms']:.0f} ms = {report['gemm_gflops']:.1f} GFLOP/s",
        ),
        ("matmul efficiency", f"{100 * report['matmul_efficiency']:.0f}%"),
        ("hours per 100k env steps", f"{report['hours_per_100k_env_steps']:.1f}"),
    ]
    width = max(len(k) for k, _ in rows)
    print("DreamerV3-lite training speed")
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
