"""Episode evaluation with one meaning everywhere: per-episode return, length and success.

Success is the env's `info["is_success"]` at an episode's last step (HWM envs report whether the
return so far reached the task's bar); envs without it count as unsuccessful.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import gymnasium as gym
import numpy as np


@dataclass(frozen=True)
class EvalResult:
    """Per-episode returns, lengths and successes. It unpacks as the agent protocol's
    `returns, successes = agent.evaluate(env, episodes)`; the lengths are an attribute."""

    returns: tuple[float, ...]
    lengths: tuple[int, ...]
    successes: tuple[bool, ...]

    def __iter__(self) -> Iterator[tuple[float, ...] | tuple[bool, ...]]:
        return iter((self.returns, self.successes))

    @property
    def mean_return(self) -> float:
        return float(np.mean(self.returns))

    @property
    def std_return(self) -> float:
        return float(np.std(self.returns))

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.successes))

    def summary(self) -> dict[str, float]:
        return {
            "return_mean": self.mean_return,
            "return_std": self.std_return,
            "length_mean": float(np.mean(self.lengths)),
            "success_rate": self.success_rate,
            "episodes": len(self.returns),
        }


def run_episodes(
    env: gym.Env,
    act: Callable[[np.ndarray], np.ndarray],
    episodes: int,
    seed: int = 0,
    reset: Callable[[], None] | None = None,
) -> EvalResult:
    """Run `episodes` episodes seeded `seed, seed+1, ...`; `act(obs)` picks each action.

    `reset` (optional) is called before each episode, e.g. to clear an agent's planner state.
    """
    if not isinstance(episodes, int) or isinstance(episodes, bool) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    returns, lengths, successes = [], [], []
    for k in range(episodes):
        if reset is not None:
            reset()
        obs, _ = env.reset(seed=seed + k)
        total, steps, done, info = 0.0, 0, False, {}
        while not done:
            obs, reward, terminated, truncated, info = env.step(act(obs))
            total += float(reward)
            steps += 1
            done = terminated or truncated
        returns.append(total)
        lengths.append(steps)
        successes.append(bool(info.get("is_success", False)))
    return EvalResult(tuple(returns), tuple(lengths), tuple(successes))
