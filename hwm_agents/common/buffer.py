"""An episode-aware replay buffer of sub-trajectories (float32 numpy ring storage).

Row k of an episode holds (obs_k, action_k, reward_k, terminated_k, extras_k); the episode's last
row holds its final observation with NaN action and reward, so a terminated episode's last
transition has a next observation and a truncated one can still bootstrap from it. A
sub-trajectory of length H+1 starting at row i is valid only when rows i..i+H belong to the same
episode and were written in order — it never crosses an episode boundary or the ring's write
head. Terminated (a true end: no bootstrap) and truncated (time limit: bootstrap) stay apart: only
`terminated` is stored; truncation just closes the episode.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Batch:
    """Sub-trajectories, time-major: obs (H+1, B, obs), actions/rewards/terminated (H, B, ·);
    `extras` (H, B, ·) are those stored with obs_0..obs_{H−1}, `next_extras` (H, B, ·) those of
    obs_1..obs_H (NaN where that is its episode's final observation, which has none)."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    extras: Mapping[str, np.ndarray]
    next_extras: Mapping[str, np.ndarray]


@dataclass(frozen=True)
class SequenceBatch:
    """Fixed-length sequences, time-major (T, B, ·), padded past their episode's end.

    Step k holds the observation o_k, the action a_{k−1} that led to it, the reward r_{k−1} of
    that transition and whether o_k is terminal; `mask` marks steps inside the sequence's episode
    and `has_prev` the steps whose incoming transition is stored (step 0 of a window that starts
    mid-episode has one; the first step of an episode does not). Step 0's `prev_action` is zero.
    """

    obs: np.ndarray
    prev_action: np.ndarray
    reward: np.ndarray
    terminal: np.ndarray
    mask: np.ndarray
    has_prev: np.ndarray


class EpisodeReplayBuffer:
    """Ring buffer of `capacity` rows; see the module docstring for the row layout.

    Usage: `start_episode(obs)` once per episode, then `add(action, reward, terminated, next_obs,
    **extras)` per step; `sample(batch, horizon, rng)` returns a `Batch`.
    """

    def __init__(
        self, capacity: int, obs_dim: int, action_dim: int, extras: Mapping[str, int] | None = None
    ) -> None:
        if capacity < 2:
            raise ValueError(f"capacity must be >= 2, got {capacity}")
        self.capacity, self.obs_dim, self.action_dim = int(capacity), int(obs_dim), int(action_dim)
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.actions = np.zeros((capacity, action_dim), np.float32)  # lazily paged
        self.rewards = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.extras = {
            name: np.zeros((capacity, size), np.float32) for name, size in (extras or {}).items()
        }
        self.episode = np.full(capacity, -1, np.int64)  # episode id of each row
        self.index = np.zeros(capacity, np.int64)  # row's step within its episode
        self.head = 0  # next row to write
        self.size = 0
        self.episodes = 0
        self.transitions = 0
        self._open = False

    @property
    def bytes_per_transition(self) -> int:
        """Storage bytes per row (one row per transition, plus one per episode)."""
        arrays = [
            self.obs,
            self.actions,
            self.rewards,
            self.terminated,
            self.episode,
            self.index,
            *self.extras.values(),
        ]
        return sum(a.itemsize * (a.size // self.capacity) for a in arrays)

    def _write(self, obs: np.ndarray, step: int) -> None:
        row = self.head
        self.obs[row] = obs
        self.actions[row] = np.nan
        self.rewards[row] = np.nan
        self.terminated[row] = 0.0
        for array in self.extras.values():
            array[row] = np.nan
        self.episode[row] = self.episodes - 1
        self.index[row] = step
        self.head = (row + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def start_episode(self, obs: np.ndarray) -> None:
        obs = np.asarray(obs, np.float32).reshape(-1)
        if obs.shape != (self.obs_dim,):
            raise ValueError(f"obs has shape {obs.shape}; the buffer stores ({self.obs_dim},)")
        self.episodes += 1
        self._open = True
        self._step = 0
        self._write(obs, 0)

    def add(
        self,
        action: np.ndarray,
        reward: float,
        terminated: bool,
        next_obs: np.ndarray,
        **extras: np.ndarray,
    ) -> None:
        """Record the transition from the last stored observation; `next_obs` becomes the last."""
        if not self._open:
            raise RuntimeError("call start_episode(obs) before add()")
        if set(extras) != set(self.extras):
            raise ValueError(
                f"extras {sorted(extras)} do not match the buffer's {sorted(self.extras)}"
            )
        row = (self.head - 1) % self.capacity
        self.actions[row] = np.asarray(action, np.float32).reshape(self.action_dim)
        self.rewards[row] = reward
        self.terminated[row] = float(terminated)
        for name, value in extras.items():
            self.extras[name][row] = np.asarray(value, np.float32).reshape(-1)
        self._step += 1
        self.transitions += 1
        self._write(np.asarray(next_obs, np.float32).reshape(self.obs_dim), self._step)
        if terminated:
            self._open = False

    def end_episode(self) -> None:
        """Close the episode (after a truncation); the next step must `start_episode`."""
        self._open = False

    def num_valid(self, horizon: int) -> int:
        """How many sub-trajectories of `horizon` transitions the buffer holds."""
        return int(self._valid(np.arange(self.size), horizon).sum())

    def _valid(self, starts: np.ndarray, horizon: int) -> np.ndarray:
        ends = (starts + horizon) % self.capacity
        written = ends < self.size if self.size < self.capacity else np.ones_like(starts, bool)
        return (
            written
            & (self.episode[starts] == self.episode[ends])
            & (self.index[ends] == self.index[starts] + horizon)
            & (self.episode[starts] >= 0)
        )

    def sample(
        self,
        batch_size: int,
        horizon: int,
        rng: np.random.Generator,
        by_episode: bool = False,
    ) -> Batch:
        """`batch_size` sub-trajectories of `horizon` transitions within one episode: uniform
        over every valid window, or `by_episode` as the official TD-MPC2 buffer draws them."""
        if by_episode:  # it finds every window itself: no separate count first
            starts = self._episode_starts(batch_size, horizon, rng)
        else:
            if self.num_valid(horizon) == 0:
                raise _nothing_to_sample(horizon)
            starts = np.empty(0, np.int64)
            while starts.size < batch_size:
                candidates = rng.integers(0, self.size, size=2 * (batch_size - starts.size) + 8)
                starts = np.concatenate([starts, candidates[self._valid(candidates, horizon)]])
            starts = starts[:batch_size]
        rows = (starts[None, :] + np.arange(horizon + 1)[:, None]) % self.capacity  # (H+1, B)
        steps = rows[:-1]
        return Batch(
            obs=self.obs[rows],
            actions=self.actions[steps],
            rewards=self.rewards[steps],
            terminated=self.terminated[steps],
            extras={name: array[steps] for name, array in self.extras.items()},
            next_extras={name: array[rows[1:]] for name, array in self.extras.items()},
        )

    def sample_sequences(
        self, batch_size: int, length: int, rng: np.random.Generator
    ) -> SequenceBatch:
        """`batch_size` windows of `length` steps starting at uniform rows, padded (and masked)
        past their episode's end — for sequence models (DreamerV3), which must also replay
        episodes shorter than the window: a humanoid that falls within 64 steps."""
        if self.size < 2 or self.transitions == 0:
            raise ValueError("the buffer holds no transition yet")
        if batch_size < 1 or length < 1:
            raise ValueError(f"need batch_size >= 1 and length >= 1, got {batch_size}, {length}")
        size, capacity, full = self.size, self.capacity, self.size == self.capacity
        starts = rng.integers(0, size, batch_size)
        steps = np.arange(length)[:, None]
        rows = (starts[None, :] + steps) % capacity  # (T, B)
        prev = (rows - 1) % capacity
        episode, index = self.episode, self.index
        written = np.ones_like(rows, bool) if full else rows < size
        mask = written & (episode[rows] == episode[starts]) & (index[rows] == index[starts] + steps)
        mask = np.logical_and.accumulate(mask, axis=0)
        prev_written = np.ones_like(prev, bool) if full else prev < size
        has_prev = (
            mask
            & prev_written
            & (episode[prev] == episode[rows])
            & (index[prev] + 1 == index[rows])
        )
        obs = np.where(mask[..., None], self.obs[rows], 0.0).astype(np.float32)
        prev_action = np.where(
            has_prev[..., None] & (steps[..., None] > 0), self.actions[prev], 0.0
        ).astype(np.float32)  # step 0 starts from a zero action
        reward = np.where(has_prev, self.rewards[prev], 0.0).astype(np.float32)
        terminal = np.where(has_prev, self.terminated[prev], 0.0).astype(np.float32)
        return SequenceBatch(
            obs, prev_action, reward, terminal, mask.astype(np.float32), has_prev.astype(np.float32)
        )

    def _episode_starts(
        self, batch_size: int, horizon: int, rng: np.random.Generator
    ) -> np.ndarray:
        """Window starts as torchrl's SliceSampler draws them over finished episodes (the
        official buffer adds an episode when it ends): an episode uniformly among those holding
        a window, then a window uniformly inside it — a short episode (a fall) weighs as much
        as a long one. Only while no finished episode holds a window, the open one is used."""
        oldest = self.head if self.size == self.capacity else 0
        order = (oldest + np.arange(self.size)) % self.capacity  # oldest row first
        starts = order[self._valid(order, horizon)]  # episode ids never decrease along it
        if starts.size == 0:
            raise _nothing_to_sample(horizon)
        if self._open:
            finished = starts[self.episode[starts] != self.episodes - 1]
            starts = finished if finished.size else starts
        episode = self.episode[starts]
        first = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])  # each episode's first
        counts = np.diff(np.r_[first, starts.size])
        pick = rng.integers(0, first.size, size=batch_size)
        offset = (rng.random(batch_size) * counts[pick]).astype(np.int64)
        return starts[first[pick] + offset]

    # --- checkpointing --------------------------------------------------------------------------
    def state(self) -> tuple[dict[str, np.ndarray], dict[str, int | bool]]:
        arrays = {
            "obs": self.obs,
            "actions": self.actions,
            "rewards": self.rewards,
            "terminated": self.terminated,
            "episode": self.episode,
            "index": self.index,
            **{f"extra/{k}": v for k, v in self.extras.items()},
        }
        n = self.size
        arrays = {k: v[:n] for k, v in arrays.items()}  # a full ring is stored whole
        meta = {
            "capacity": self.capacity,
            "head": self.head,
            "size": self.size,
            "episodes": self.episodes,
            "transitions": self.transitions,
            "open": False,
        }
        return arrays, meta

    def load_state(self, arrays: Mapping[str, np.ndarray], meta: Mapping[str, int]) -> None:
        """Restore `state()`; the open episode (if any) is closed: learning restarts one."""
        n = int(meta["size"])
        if n > self.capacity:
            raise ValueError(f"saved buffer holds {n} rows; this one has capacity {self.capacity}")
        self.obs[:n] = arrays["obs"]
        self.actions[:n] = arrays["actions"]
        self.rewards[:n] = arrays["rewards"]
        self.terminated[:n] = arrays["terminated"]
        self.episode[:n] = arrays["episode"]
        self.index[:n] = arrays["index"]
        for name, array in self.extras.items():
            array[:n] = arrays[f"extra/{name}"]
        self.size = n
        self.head = int(meta["head"]) % self.capacity if n == self.capacity else n
        self.episodes, self.transitions = int(meta["episodes"]), int(meta["transitions"])
        self._open = False


def _nothing_to_sample(horizon: int) -> ValueError:
    return ValueError(f"the buffer holds no sub-trajectory of {horizon} transitions yet")
