"""Where a trained MetaWorld agent's MPPI puts a_ref, and what a_ref in its objective would do.

On a checkpoint, over seeded evaluation episodes (the leaderboard's seeds, or `--seed`'s: other
seeds check a choice made on the leaderboard's), this reports:
1. with the run's own config: the evaluation return, the rank of the exact a_ref candidate
   among MPPI's samples by the model's value estimate, how often it is an elite, the distance
   ‖a − a_ref‖ of the action taken, the candidates' mean |value|, and where the policy prior's
   mean action π lies (‖π − a_ref‖, and the cosine between a − a_ref and π − a_ref: whether
   MPPI leaves a_ref in π's direction), and the value's two terms (the model's discounted
   rewards over the horizon, γ^H·Q at its end) for the exact a_ref candidate and for MPPI's
   best candidate: which of them makes MPPI leave a_ref;
2. a_ref alone, with the run's learned gate (no TD-MPC2 at act time);
3. the same as 1. with `mpc_ref_coef` = c at act time, for each `--coefs` value (in the units
   of `--scale`: absolute, or the candidates' mean |value|, `mpc_ref_scale`).
`--set key=value` changes the config at act time for all of them (e.g. `plan_pessimism=1`),
and for the updates of `--updates`;
`--reference-only` runs 2. alone (no MPPI: minutes, not an hour, for many episodes), and
`--policy-only` the policy prior's mean action alone (`mpc=False`) with its distance to a_ref:
what the critic's TD target and MPPI's terminal value follow by default. `--updates N` first
trains the agent N more updates on its own buffer under `--set`'s changes (e.g.
`guidance_coef=1`: does a stronger pull toward a_ref make π follow the experts?).

    python tools/mppi_reference_probe.py zoo/results/reference/door/metaworld/door/seed0 \
        --env HWM-Door-v0 --episodes 3 --coefs 0 0.3 1 3 10
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import hwm_envs  # noqa: F401
from hwm_agents.common.checkpoint import CheckpointError
from hwm_agents.common.config import ConfigError, parse_overrides
from hwm_agents.common.evaluation import EvalResult, run_episodes
from hwm_agents.hierarchical import MetaWorldAgent
from hwm_agents.hierarchical.agent import Reference
from hwm_zoo.train import EVAL_SEED


def successes(result: EvalResult) -> str:
    return f"success in {sum(result.successes)} of {len(result.successes)}"


def policy_mean(agent: MetaWorldAgent, obs: np.ndarray) -> np.ndarray:
    """π's mean action tanh(μ(z)) at `obs`, in the agent's units."""
    x = torch.as_tensor(np.asarray(obs, np.float32), device=agent.device)
    return agent.policy_action(x).float().cpu().numpy()


def guided_episodes(
    agent: MetaWorldAgent, env: gym.Env, episodes: int, label: str, seed: int = EVAL_SEED
) -> None:
    """The agent's own evaluation episodes (as `evaluate`), watching MPPI's last iteration."""
    values: list[torch.Tensor] = []
    last_args: list[tuple[torch.Tensor, ...]] = []
    estimate = agent._value

    def spy(*args: torch.Tensor) -> torch.Tensor:
        value = estimate(*args)
        values.append(value.float())
        last_args[:] = [args]
        return value

    agent._value = spy
    agent.bind(env)
    exact = agent.cfg.num_pi_trajs  # the first expert candidate is a_ref itself
    ranks, distances, scales, pi_distances, cosines = [], [], [], [], []
    parts: list[tuple[float, float, float, float]] = []  # a_ref's and the best's two terms

    def act(obs: np.ndarray) -> np.ndarray:
        values.clear()
        ref = agent.fuse(agent._acting_guide, obs)
        action = agent._guided_action(obs, ref, deterministic=True)
        order = torch.argsort(values[-1], descending=True)
        ranks.append(int((order == exact).nonzero()[0]) + 1)
        parts.append(value_terms(agent, ref, last_args[0], (exact, int(order[0]))))
        scales.append(float(values[-1].abs().mean()))
        offset = action - ref.a_ref
        distances.append(float(np.linalg.norm(offset)))
        pi_offset = policy_mean(agent, obs) - ref.a_ref
        pi_distances.append(float(np.linalg.norm(pi_offset)))
        norms = np.linalg.norm(offset) * np.linalg.norm(pi_offset)
        if norms > 1e-8:
            cosines.append(float(offset @ pi_offset / norms))
        return agent.rescaler.to_env(action)

    try:
        result = run_episodes(env, act, episodes, seed, reset=agent.reset)
    finally:
        agent._value = estimate
    ranks_arr = np.array(ranks)
    terms = np.median(np.array(parts), axis=0)
    print(
        f"{label}: return {result.mean_return:.1f} ± {result.std_return:.1f}, length "
        f"{np.mean(result.lengths):.0f}, {successes(result)}; a_ref's rank among MPPI's "
        f"{agent.cfg.num_samples} candidates (last iteration): median "
        f"{np.median(ranks_arr):.0f}, an elite (top "
        f"{agent.cfg.num_elites}) in {np.mean(ranks_arr <= agent.cfg.num_elites):.0%} of "
        f"{len(ranks)} steps; ‖a − a_ref‖ mean {np.mean(distances):.2f}; the candidates' mean "
        f"|value| {np.median(scales):.1f} (median over steps); the policy prior's mean action "
        f"π: ‖π − a_ref‖ mean {np.mean(pi_distances):.2f}, cos(a − a_ref, π − a_ref) mean "
        f"{np.mean(cosines) if cosines else float('nan'):.2f}; value terms (median over steps), "
        f"the a_ref candidate: rewards {terms[0]:.1f} + terminal {terms[1]:.1f}, MPPI's best: "
        f"rewards {terms[2]:.1f} + terminal {terms[3]:.1f}",
        flush=True,
    )


@torch.no_grad()
def value_terms(
    agent: MetaWorldAgent, ref: Reference, args: tuple[torch.Tensor, ...], pick: tuple[int, int]
) -> tuple[float, float, float, float]:
    """The last MPPI iteration's value terms (discounted rewards, γ^H·alive·Q) of two of its
    candidates, recomputed with the same inputs (and a_ref, which the terminal action may use)."""
    z, actions, pi_noise, members = args
    idx = torch.tensor(pick, device=z.device)
    agent._reference = ref
    try:
        with agent._autocast():
            rewards, weight, q = agent._value_parts(z[idx], actions[:, idx], pi_noise[idx], members)
    finally:
        agent._reference = None
    terminal = (weight * q).float()
    rewards = rewards.float()
    return (float(rewards[0]), float(terminal[0]), float(rewards[1]), float(terminal[1]))


def reference_alone(
    agent: MetaWorldAgent, env: gym.Env, episodes: int, seed: int = EVAL_SEED
) -> None:
    agent.bind(env)
    gates = []

    def act(obs: np.ndarray) -> np.ndarray:
        ref = agent.fuse(agent._acting_guide, obs)
        gates.append(ref.p)
        return agent.rescaler.to_env(ref.a_ref)

    result = run_episodes(env, act, episodes, seed, reset=agent.reset)
    p = {n: round(float(v), 2) for n, v in zip(agent.expert_names, np.mean(gates, 0), strict=True)}
    print(
        f"a_ref alone (learned gate, α {agent.cfg.alpha}): return {result.mean_return:.1f} ± "
        f"{result.std_return:.1f}, length {np.mean(result.lengths):.0f}, {successes(result)}; "
        f"mean p {p}"
    )


def policy_alone(agent: MetaWorldAgent, env: gym.Env, episodes: int, seed: int = EVAL_SEED) -> None:
    agent.bind(env)
    distances = []

    def act(obs: np.ndarray) -> np.ndarray:
        ref = agent.fuse(agent._acting_guide, obs)
        action = policy_mean(agent, obs)
        distances.append(float(np.linalg.norm(action - ref.a_ref)))
        return agent.rescaler.to_env(action)

    result = run_episodes(env, act, episodes, seed, reset=agent.reset)
    print(
        f"π alone (the policy prior's mean action, no planning): return {result.mean_return:.1f} "
        f"± {result.std_return:.1f}, length {np.mean(result.lengths):.0f}, {successes(result)}; "
        f"‖π − a_ref‖ mean {np.mean(distances):.2f}",
        flush=True,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("job", type=Path, help="a job folder holding checkpoint.*")
    parser.add_argument("--env", default="HWM-Door-v0")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--max-episode-steps", type=int, default=None, help="default: the env's")
    parser.add_argument("--coefs", nargs="*", type=float, default=[0.0, 1.0])
    parser.add_argument("--scale", choices=["absolute", "value"], default="absolute")
    parser.add_argument(
        "--seed",
        type=int,
        default=EVAL_SEED,
        help="first episode's seed (default: the leaderboard's)",
    )
    only = parser.add_mutually_exclusive_group()
    only.add_argument(
        "--reference-only", action="store_true", help="only a_ref alone (no MPPI episodes)"
    )
    only.add_argument("--policy-only", action="store_true", help="only π alone (no MPPI episodes)")
    parser.add_argument(
        "--updates", type=int, default=0, help="train this many more updates first (default 0)"
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="act-time config change for every line, e.g. plan_pessimism=1",
    )
    args = parser.parse_args(argv)
    if args.updates < 0:
        parser.error(f"--updates must be >= 0, got {args.updates}")
    torch.set_num_threads(1)

    def make() -> gym.Env:
        return gym.make(args.env, max_episode_steps=args.max_episode_steps)

    try:  # a missing or foreign checkpoint: a usage error, not a traceback
        agent = MetaWorldAgent.load(args.job / "checkpoint", make())
    except (CheckpointError, ValueError) as error:
        parser.error(str(error))
    try:
        agent.cfg = dataclasses.replace(agent.cfg, **parse_overrides(args.set))
    except (ConfigError, TypeError, ValueError) as error:
        parser.error(f"--set: {error}")
    when = "for the updates and at act time" if args.updates else "at act time"
    changed = f"; {when} {', '.join(args.set)}" if args.set else ""
    print(f"{args.job}: {agent.num_timesteps} steps; episode seeds from {args.seed}{changed}")
    if args.updates:
        terms = [agent.update() for _ in range(args.updates)]
        guidance = [t.get("guidance", math.nan) for t in (terms[0], terms[-1])]
        print(
            f"then {args.updates} more updates on its buffer: the guidance term "
            f"mean_t ‖π − a_ref‖² on the batch {guidance[0]:.3f} → {guidance[1]:.3f}",
            flush=True,
        )
    if args.policy_only:
        policy_alone(agent, make(), args.episodes, args.seed)
        return
    if args.reference_only:
        reference_alone(agent, make(), args.episodes, args.seed)
        return
    own = agent.cfg
    guided_episodes(
        agent,
        make(),
        args.episodes,
        f"the run's own MPPI (mpc_ref_coef {own.mpc_ref_coef:g}, {own.mpc_ref_scale})",
        args.seed,
    )
    reference_alone(agent, make(), args.episodes, args.seed)
    for coef in args.coefs:
        agent.cfg = dataclasses.replace(own, mpc_ref_coef=coef, mpc_ref_scale=args.scale)
        label = f"mpc_ref_coef {coef:g} ({args.scale})"
        guided_episodes(agent, make(), args.episodes, label, args.seed)
    agent.cfg = own


if __name__ == "__main__":
    main()
