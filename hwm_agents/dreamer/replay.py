"""Fixed-length training sequences from an `EpisodeReplayBuffer`, padded past an episode's end.

`EpisodeReplayBuffer.sample` only returns windows that lie wholly inside one episode, so an
episode shorter than the window (a humanoid that falls within 64 steps) would never be replayed
and its fall never taught to the continue head. Here a window may start at any stored row; the
steps after its episode's end are padding, marked by `mask` and left out of every loss.

Step k of a sequence holds Dreamer's alignment: the observation o_k, the action a_{k−1} that led
to it, the reward r_{k−1} of that transition and whether o_k is terminal. Each sequence starts
from the RSSM's learned initial state with a zero previous action (V1/NM512 style), so Dreamer's
`is_first` flag is not needed: sequences never cross episodes. The incoming transition of step
0 is still read when it exists (the window starts mid-episode), for the reward and continue
targets; `has_prev` marks where it does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hwm_agents.common.buffer import EpisodeReplayBuffer


@dataclass(frozen=True)
class SequenceBatch:
    """Time-major (T, B, ·): obs, prev_action, reward, terminal, mask and has_prev."""

    obs: np.ndarray
    prev_action: np.ndarray
    reward: np.ndarray
    terminal: np.ndarray
    mask: np.ndarray  # step k belongs to the sequence's episode
    has_prev: np.ndarray  # the transition into step k is known (reward/terminal are targets)


def sample_sequences(buffer: EpisodeReplayBuffer, batch_size: int, length: int,
                     rng: np.random.Generator) -> SequenceBatch:
    """`batch_size` sequences of `length` steps whose start rows are uniform over the buffer."""
    if buffer.size < 2 or buffer.transitions == 0:
        raise ValueError("the buffer holds no transition yet")
    if batch_size < 1 or length < 1:
        raise ValueError(f"need batch_size >= 1 and length >= 1, got {batch_size}, {length}")
    size, capacity, full = buffer.size, buffer.capacity, buffer.size == buffer.capacity
    starts = rng.integers(0, size, batch_size)
    steps = np.arange(length)[:, None]
    rows = (starts[None, :] + steps) % capacity  # (T, B)
    prev = (rows - 1) % capacity
    episode, index = buffer.episode, buffer.index
    written = np.ones_like(rows, bool) if full else rows < size
    mask = written & (episode[rows] == episode[starts]) & (index[rows] == index[starts] + steps)
    mask = np.logical_and.accumulate(mask, axis=0)
    prev_written = np.ones_like(prev, bool) if full else prev < size
    has_prev = mask & prev_written & (episode[prev] == episode[rows]) & (
        index[prev] + 1 == index[rows])
    obs = np.where(mask[..., None], buffer.obs[rows], 0.0).astype(np.float32)
    prev_action = np.where(has_prev[..., None] & (steps[..., None] > 0), buffer.actions[prev],
                           0.0).astype(np.float32)  # step 0 starts from a zero action
    reward = np.where(has_prev, buffer.rewards[prev], 0.0).astype(np.float32)
    terminal = np.where(has_prev, buffer.terminated[prev], 0.0).astype(np.float32)
    return SequenceBatch(obs, prev_action, reward, terminal, mask.astype(np.float32),
                         has_prev.astype(np.float32))
