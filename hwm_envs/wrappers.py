"""Wrappers: the instruction as an observation, and recording an episode to mp4."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

MAX_INSTRUCTION_LENGTH = 256
# The characters of the raw-text instruction space: printable ASCII, chr(32) (space) to chr(126).
INSTRUCTION_CHARSET = "".join(chr(c) for c in range(32, 127))


class InstructionObservation(gym.ObservationWrapper):
    """Adds the episode's instruction to the observation: `Dict(state=Box, instruction=...)`.

    Without `embed`, the instruction is the raw string in `spaces.Text` (1 to 256 printable
    ASCII characters); an instruction outside that space (e.g. "Öffne die Tür", a newline, 257
    characters) raises ValueError when it is set, so that every observation lies in the declared
    space. With `embed`, a callable mapping a string to a fixed-size vector (e.g. a sentence
    encoder), it is that vector (`Box(embedding_dim)`) and any text goes. Embeddings are cached
    per distinct instruction string, since the instruction changes only at reset. SB3 rejects
    `spaces.Text`; use `embed` there.
    """

    def __init__(
        self,
        env: gym.Env,
        embed: Callable[[str], np.ndarray] | None = None,
        embedding_dim: int | None = None,
    ) -> None:
        super().__init__(env)
        if not isinstance(env.observation_space, spaces.Box):
            raise TypeError(
                f"InstructionObservation needs a Box observation space, got {env.observation_space}"
            )
        self._embed = embed
        self._cache: dict[str, np.ndarray] = {}
        self._checked_text: str | None = None  # the last instruction found inside the Text space
        if embed is None:
            if embedding_dim is not None:
                raise ValueError("embedding_dim is only meaningful together with embed")
            instruction_space: spaces.Space = spaces.Text(
                max_length=MAX_INSTRUCTION_LENGTH, min_length=1, charset=INSTRUCTION_CHARSET
            )
        else:
            if not callable(embed):
                raise TypeError("embed must be a callable str -> np.ndarray")
            probe = self._embedding(self._instruction())
            if embedding_dim is not None and probe.shape != (embedding_dim,):
                raise ValueError(
                    f"embed returned shape {probe.shape}, but embedding_dim={embedding_dim}"
                )
            instruction_space = spaces.Box(-np.inf, np.inf, shape=probe.shape, dtype=np.float32)
        self.observation_space = spaces.Dict(
            {"state": env.observation_space, "instruction": instruction_space}
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        text = options.get("instruction") if isinstance(options, dict) else None
        if isinstance(text, str):
            self._check_text(text)  # before the env resets, so a refused one changes nothing
        return super().reset(seed=seed, options=options)

    def _instruction(self) -> str:
        return self.env.unwrapped.instruction

    def _check_text(self, text: str) -> None:
        """Raises ValueError unless `text` lies in the Text instruction space (no-op with embed)."""
        if self._embed is not None or text is self._checked_text:
            return
        if self.observation_space["instruction"].contains(text):
            self._checked_text = text
            return
        bad = sorted(set(text) - set(INSTRUCTION_CHARSET))
        shown = repr(text) if len(text) <= 80 else f"{text[:80]!r}..."
        raise ValueError(
            f"instruction {shown} is outside the observation space Text(1 to "
            f"{MAX_INSTRUCTION_LENGTH} printable ASCII characters, chr(32) to chr(126)): it has "
            f"{len(text)} characters"
            + (f", and characters {bad} outside that set" if bad else "")
            + "; InstructionObservation(env, embed=...) takes any text"
        )

    def _embedding(self, text: str) -> np.ndarray:
        if text not in self._cache:
            vector = np.asarray(self._embed(text), dtype=np.float32)
            if vector.ndim != 1 or not np.all(np.isfinite(vector)):
                raise ValueError(f"embed must return a finite 1-d vector, got shape {vector.shape}")
            self._cache[text] = vector
        return self._cache[text]

    def observation(self, observation: np.ndarray) -> dict[str, Any]:
        text = self._instruction()
        if self._embed is None:
            self._check_text(text)  # also catches an instruction set on the env directly
            return {"state": observation, "instruction": text}
        return {"state": observation, "instruction": self._embedding(text)}


def record_episode(
    env: gym.Env,
    path: str | Path,
    policy: Callable[[np.ndarray], np.ndarray] | None = None,
    max_steps: int | None = None,
    seed: int | None = None,
    fps: int | None = None,
) -> dict[str, Any]:
    """Rolls out one episode, writes it to `path` (mp4) and returns a summary.

    `env` must have `render_mode="rgb_array"`; `policy` maps an observation to an action
    (default: zero actions). Returns the episode return, length, success and the frame count.
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError("record_episode needs an env made with render_mode='rgb_array'")
    if max_steps is not None and max_steps <= 0:
        raise ValueError(f"max_steps must be positive, got {max_steps}")
    import imageio.v2 as imageio  # imported here: only recording needs it

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fps = fps or int(env.metadata.get("render_fps", 50))
    obs, info = env.reset(seed=seed)
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    total, steps, success = 0.0, 0, False
    with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=8) as writer:
        writer.append_data(env.render())
        while max_steps is None or steps < max_steps:
            action = zero if policy is None else policy(obs)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            steps += 1
            writer.append_data(env.render())
            if terminated or truncated:
                success = bool(info.get("is_success", False))
                break
    return {
        "return": total,
        "length": steps,
        "is_success": success,
        "frames": steps + 1,
        "path": str(path),
    }
