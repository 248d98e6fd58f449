"""Where the MetaWorld gate goes when it trains against a fixed critic, for each weight c of its
pull toward the prior (`gate_entropy_coef`: c·KL(p ‖ prior)).

On a MetaWorld job's checkpoint (with its replay buffer): first the checkpoint's own gate, then
for each c a fresh gate of the same sizes and prior that takes `--steps` of the agent's own gate
steps (batches from the buffer, the checkpoint's critic and world model held fixed). Each
reports, over held-out replayed states, the mean p per expert, KL(p ‖ w) and p's largest weight,
and with `--episodes` the agent's evaluation return with that gate (its MPPI and settings as
the checkpoint's). Nothing is written.

    python tools/gate_prior_probe.py \\
        zoo/results/reference/door/superseded/metaworld_anchored_c0.001/door/seed0 \\
        --coefs 0.001 0.01 0.03 0.1 0.3 --steps 2000
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import hwm_envs  # noqa: F401
from hwm_agents.common.checkpoint import CheckpointError
from hwm_agents.hierarchical import MetaWorldAgent
from hwm_agents.hierarchical.gate import W_FLOOR, relative_entropy
from hwm_zoo.train import EVAL_SEED


def gate_batch(agent: MetaWorldAgent, rng: np.random.Generator) -> tuple:
    """A replayed batch and its first states' latents, as `MetaWorldAgent._after_update` sees
    them."""
    batch = agent.buffer.sample(agent.cfg.batch_size, agent.cfg.horizon, rng)
    with torch.no_grad():
        z = agent.model.encode(torch.from_numpy(batch.obs[0]).to(agent.device)).float()
    return batch, z.unsqueeze(0)


def describe(agent: MetaWorldAgent, batch, z: torch.Tensor) -> str:
    x = z[0] if agent.cfg.gate_input == "latent" else torch.from_numpy(batch.obs[0])
    w = torch.from_numpy(batch.extras["w"][0]).to(agent.device)
    with torch.no_grad():
        logits = agent.gate.logits(x, w)
        p = torch.softmax(logits, -1)
        kl = relative_entropy(logits, w.clamp_min(W_FLOOR).log())
    mean_p = {n: round(float(v), 3) for n, v in zip(agent.expert_names, p.mean(0), strict=True)}
    mean_w = {n: round(float(v), 3) for n, v in zip(agent.expert_names, w.mean(0), strict=True)}
    return (
        f"mean p {mean_p} (mean w {mean_w}); KL(p ‖ w) {float(kl.mean()):.3f}, "
        f"p_max {float(p.max(-1).values.mean()):.3f}"
    )


def evaluate(agent: MetaWorldAgent, env_id: str, episodes: int) -> str:
    if episodes == 0:
        return ""
    result = agent.evaluate(gym.make(env_id), episodes, seed=EVAL_SEED)
    return (
        f"; evaluation {result.mean_return:.1f} ± {result.std_return:.1f}, lengths "
        f"{[int(n) for n in result.lengths]}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("job", type=Path, help="a MetaWorld job folder holding checkpoint.*")
    parser.add_argument("--env", default="HWM-Door-v0")
    parser.add_argument("--coefs", nargs="+", type=float, default=[0.001, 0.01, 0.1])
    parser.add_argument("--steps", type=int, default=2000, help="gate steps per coefficient")
    parser.add_argument("--episodes", type=int, default=0, help="evaluation episodes per gate")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.steps < 1 or args.episodes < 0 or any(c < 0 for c in args.coefs):
        parser.error("--steps must be >= 1, --episodes >= 0 and every coefficient >= 0")
    torch.set_num_threads(1)
    try:  # a missing or foreign checkpoint: a usage error, not a traceback
        agent = MetaWorldAgent.load(args.job / "checkpoint", gym.make(args.env))
    except (CheckpointError, ValueError) as error:
        parser.error(str(error))
    cfg = agent.cfg
    if agent.buffer.transitions == 0:
        raise SystemExit(f"{args.job}: the checkpoint holds no replay buffer")
    held_out = gate_batch(agent, np.random.default_rng(args.seed + 1))
    print(
        f"{args.job}: {agent.num_timesteps} steps, prior {cfg.gate_prior}, α {cfg.alpha}, "
        f"the run's c {cfg.gate_entropy_coef:g}; {args.steps} gate steps per c, fixed critic"
    )
    own = evaluate(agent, args.env, args.episodes)
    print(f"checkpoint's gate: {describe(agent, *held_out)}{own}")
    for coef in args.coefs:
        torch.manual_seed(args.seed)
        agent.cfg = dataclasses.replace(cfg, gate_entropy_coef=coef)
        agent.gate, agent.gate_trainer = agent.new_gate()
        rng = np.random.default_rng(args.seed)
        for _ in range(args.steps):
            agent._after_update(*gate_batch(agent, rng))
        print(
            f"c {coef:g}: {describe(agent, *held_out)}{evaluate(agent, args.env, args.episodes)}",
            flush=True,
        )


if __name__ == "__main__":
    main()
