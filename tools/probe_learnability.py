"""Probe: does SB3 PPO learn to stand on HWM-Stand within a short budget? (env sanity check)

Not an expert trainer (that is `hwm-zoo train-expert`, to come): a quick check that the robot
model is trainable, using the shaping legged-robot practice uses — actions scaled to
`--action-scale` of the range around the standing keyframe, an alive bonus, a posture penalty
and early termination when the pelvis drops below 0.6 m during training. Evaluation is on the
unshaped HWM-Stand reward (action scaling kept, as it is part of the policy).

    python tools/probe_learnability.py [--steps 1000000] [--envs 4] [--out runs/probe_stand]
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym
import numpy as np

import hwm_envs  # noqa: F401


class ScaledActions(gym.ActionWrapper):
    """Policy actions in [-1, 1] become `scale` times the env's (keyframe-centred) actions."""

    def __init__(self, env: gym.Env, scale: float) -> None:
        super().__init__(env)
        self.scale = scale

    def action(self, action: np.ndarray) -> np.ndarray:
        return self.scale * np.clip(action, -1.0, 1.0)


class StandShaping(gym.Wrapper):
    """Training-only shaping: + alive bonus - posture penalty, and an early fall termination."""

    def __init__(
        self, env: gym.Env, alive: float = 1.0, posture: float = 0.05, min_pelvis: float = 0.6
    ) -> None:
        super().__init__(env)
        self.alive, self.posture, self.min_pelvis = alive, posture, min_pelvis
        base = env.unwrapped
        self._joints = base.obs_layout["proprio"].start + 5 + np.arange(19)
        self._keyframe = base.robot.keyframe_ctrl

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        deviation = obs[self._joints] - self._keyframe
        reward = reward + self.alive - self.posture * float(deviation @ deviation)
        if obs[0] < self.min_pelvis:
            terminated = True
        return obs, reward, terminated, truncated, info


def make(scale: float, shaped: bool, posture: float = 0.05):
    def thunk():
        env = ScaledActions(gym.make("HWM-Stand-v0"), scale)
        return StandShaping(env, posture=posture) if shaped else env

    return thunk


def evaluate(model, scale: float, episodes: int = 5) -> tuple[float, float, float]:
    returns, lengths = [], []
    for seed in range(episodes):
        env = make(scale, shaped=False)()
        obs, _ = env.reset(seed=1000 + seed)
        total, steps, done = 0.0, 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total, steps, done = total + reward, steps + 1, terminated or truncated
        returns.append(total)
        lengths.append(steps)
    return float(np.mean(returns)), float(np.std(returns)), float(np.mean(lengths))


def main() -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecMonitor

    from hwm_agents.sb3.agent import without_log_files

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--envs", type=int, default=4)
    parser.add_argument("--action-scale", type=float, default=0.3)
    parser.add_argument("--posture", type=float, default=0.05, help="posture penalty weight")
    parser.add_argument("--n-steps", type=int, default=1024, help="PPO rollout length per env")
    parser.add_argument("--batch-size", type=int, default=1024)
    parser.add_argument("--epochs", type=int, default=5)
    parser.add_argument("--log-std-init", type=float, default=-1.0)
    parser.add_argument("--eval-every", type=int, default=200_000)
    parser.add_argument("--out", default="runs/probe_stand")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for flag in ("steps", "envs", "n_steps", "batch_size", "epochs", "eval_every"):
        if getattr(args, flag) < 1:
            parser.error(f"--{flag.replace('_', '-')} must be >= 1, got {getattr(args, flag)}")
    if os.path.exists(os.path.join(args.out, "curve.json")):
        parser.error(f"{args.out} holds a probe's curve.json already; choose another --out")
    os.makedirs(args.out, exist_ok=True)
    venv = VecMonitor(SubprocVecEnv([make(args.action_scale, True, args.posture)] * args.envs))
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.epochs,
        learning_rate=3e-4,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.0,
        seed=args.seed,
        device="cpu",
        verbose=0,
        policy_kwargs={"net_arch": [256, 256], "log_std_init": args.log_std_init},
    )
    without_log_files(model)
    log = []
    start = time.time()
    while model.num_timesteps < args.steps:
        model.learn(args.eval_every, reset_num_timesteps=False)
        mean, std, length = evaluate(model, args.action_scale)
        ep_len = (
            float(np.mean([e["l"] for e in model.ep_info_buffer])) if model.ep_info_buffer else 0.0
        )
        row = {
            "steps": model.num_timesteps,
            "wall_s": round(time.time() - start, 1),
            "train_ep_len": ep_len,
            "eval_return": round(mean, 1),
            "eval_return_std": round(std, 1),
            "eval_len": length,
        }
        log.append(row)
        print(json.dumps(row), flush=True)
        with open(os.path.join(args.out, "curve.json"), "w") as f:
            json.dump({"args": vars(args), "curve": log}, f, indent=1)
    model.save(os.path.join(args.out, "ppo_stand"))  # SB3's own zip: a probe, not a zoo expert


if __name__ == "__main__":
    main()
