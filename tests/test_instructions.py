"""Instructions: defaults, per-episode overrides, seeded paraphrases, the observation wrapper."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import hwm_envs
from hwm_envs.instructions import DEFAULT_INSTRUCTIONS, PARAPHRASES
from hwm_envs.wrappers import InstructionObservation


def test_every_task_has_a_default_and_paraphrases():
    tasks = {"stand", "walk", "run", "reach", "door"}
    assert set(DEFAULT_INSTRUCTIONS) == set(PARAPHRASES) == tasks
    for task, options in PARAPHRASES.items():
        assert len(set(options)) >= 5
        assert DEFAULT_INSTRUCTIONS[task] in options


@pytest.mark.parametrize("env_id", list(hwm_envs.ENV_IDS))
def test_default_instruction_and_reset_override(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=0)
    task = env.unwrapped.task.name
    assert env.unwrapped.instruction == info["instruction"] == DEFAULT_INSTRUCTIONS[task]
    _, info = env.reset(options={"instruction": "Do a little dance."})
    assert env.unwrapped.instruction == info["instruction"] == "Do a little dance."
    _, _, _, _, info = env.step(np.zeros(19, dtype=np.float32))
    assert info["instruction"] == "Do a little dance."
    _, info = env.reset()  # an override lasts one episode
    assert info["instruction"] == DEFAULT_INSTRUCTIONS[task]


@pytest.mark.parametrize("options", [{"instruction": ""}, {"instruction": 3}, {"goal": 1}])
def test_bad_reset_options_raise(options):
    env = gym.make("HWM-Walk-v0")
    with pytest.raises(ValueError):
        env.reset(seed=0, options=options)


def test_paraphrase_mode_is_seeded_and_covers_the_set():
    def draws(seed):
        env = gym.make("HWM-Door-v0", instruction_mode="paraphrase")
        out = [env.reset(seed=seed)[1]["instruction"]]
        out += [env.reset()[1]["instruction"] for _ in range(30)]
        return out

    first = draws(0)
    assert first == draws(0)
    assert set(first) == set(PARAPHRASES["door"])


def test_instruction_observation_text_and_embedding():
    env = InstructionObservation(gym.make("HWM-Walk-v0"))
    assert isinstance(env.observation_space["instruction"], spaces.Text)
    obs, _ = env.reset(seed=0)
    assert obs["instruction"] == DEFAULT_INSTRUCTIONS["walk"]
    assert obs["state"].shape == (49,)
    assert env.observation_space.contains(obs)

    calls = []

    def embed(text):
        calls.append(text)
        return np.full(8, len(text), dtype=np.float32)

    env = InstructionObservation(gym.make("HWM-Walk-v0"), embed=embed, embedding_dim=8)
    assert env.observation_space["instruction"].shape == (8,)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(np.zeros(19, dtype=np.float32))
    assert obs["instruction"][0] == len(DEFAULT_INSTRUCTIONS["walk"])
    assert calls == [DEFAULT_INSTRUCTIONS["walk"]]  # cached per instruction
    obs, _ = env.reset(options={"instruction": "Run!"})
    assert obs["instruction"][0] == 4
    with pytest.raises(ValueError, match="embedding_dim"):
        InstructionObservation(gym.make("HWM-Walk-v0"), embed=embed, embedding_dim=5)


def test_instruction_observation_with_the_minilm_encoder():
    """The wrapper's embedding hook with the planner's sentence encoder: Box(384), unit norm."""
    from hwm_agents.semantic.encoder import default_encoder

    env = InstructionObservation(
        gym.make("HWM-Door-v0"), embed=default_encoder().embed, embedding_dim=384
    )
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert np.linalg.norm(obs["instruction"]) == pytest.approx(1.0, abs=1e-5)
    other, _ = env.reset(options={"instruction": "Stand still."})
    assert float(obs["instruction"] @ other["instruction"]) < 0.9
