"""The expert library: verified loading, refusals, inference, and the shipped experts' skill."""

from __future__ import annotations

import json
import shutil

import gymnasium as gym
import numpy as np
import pytest
import torch

import hwm_envs
from hwm_agents.common.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from hwm_agents.common.evaluation import run_episodes
from hwm_agents.experts import library_cards, library_root, load_expert, write_manifest
from hwm_agents.experts.evaluate import bound_policy
from hwm_agents.experts.library import expert_card
from hwm_agents.experts.policy import ExpertPolicy
from hwm_agents.experts.shaping import ScaledActions, Shaping
from hwm_agents.experts.train import ExpertRecipe, make_training_env
from hwm_envs.registration import layout_hash, obs_layout_of

from helpers import EXPERT_NAMES


@pytest.fixture
def library(tmp_path):
    """A private copy of the shipped library to tamper with."""
    root = tmp_path / "experts"
    shutil.copytree(library_root(), root)
    return root


def toy_expert(parts=("proprio", "goal_rel")) -> ExpertPolicy:
    sizes = {"proprio": 49, "goal_rel": 3}
    dim = sum(sizes[p] for p in parts)
    torch.manual_seed(0)
    layers = [(torch.randn(16, dim) * 0.3, torch.zeros(16)), (torch.randn(19, 16), torch.zeros(19))]
    return ExpertPolicy(
        "toy",
        parts,
        sizes,
        layers,
        torch.full((19,), -1.0),
        torch.zeros(dim),
        torch.ones(dim),
        action_scale=0.5,
    )


def test_layout_helpers_match_the_envs():
    for env_id in hwm_envs.ENV_IDS:
        layout = gym.make(env_id).unwrapped.obs_layout
        assert {k: (v.start, v.stop) for k, v in layout.items()} == obs_layout_of(env_id)
    assert layout_hash("HWM-Stand-v0") != layout_hash("HWM-Reach-v0")


def test_batched_and_single_inference_agree():
    expert = toy_expert()
    env = gym.make("HWM-Reach-v0")
    layout = env.unwrapped.obs_layout
    obs = np.stack([env.reset(seed=s)[0] for s in range(4)])
    batched = expert.act(obs, layout)
    assert batched.shape == (4, 19) and np.abs(batched).max() <= 0.5
    for i in range(4):
        np.testing.assert_allclose(expert.act(obs[i], layout), batched[i], rtol=1e-5, atol=1e-6)
    parts = {"proprio": obs[:, layout["proprio"]], "goal_rel": obs[:, layout["goal_rel"]]}
    np.testing.assert_allclose(expert.act(parts), batched, rtol=1e-5, atol=1e-6)
    dist = expert.distribution(obs[0], layout)
    np.testing.assert_allclose(dist.mean, batched[0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(dist.std, 0.5 * np.exp(-1.0) * np.ones(19), rtol=1e-6)


def test_inference_input_errors_are_clear():
    expert = toy_expert()
    layout = gym.make("HWM-Stand-v0").unwrapped.obs_layout
    with pytest.raises(KeyError, match="goal_rel"):
        expert.act(np.zeros(49, np.float32), layout)
    with pytest.raises(ValueError, match="obs_layout"):
        expert.act(np.zeros(52, np.float32))
    with pytest.raises(ValueError, match="NaN"):
        expert.act({"proprio": np.full(49, np.nan), "goal_rel": np.zeros(3)})
    with pytest.raises(ValueError, match="shape"):
        expert.act({"proprio": np.zeros(48), "goal_rel": np.zeros(3)})


def test_target_slot_is_bound_to_the_door_handle():
    expert = toy_expert()
    env = gym.make("HWM-Door-v0")
    obs, _ = env.reset(seed=0)
    layout = env.unwrapped.obs_layout
    act = bound_policy(expert, env, "goal_rel")
    parts = {"proprio": obs[layout["proprio"]], "goal_rel": obs[layout["handle_rel"]]}
    np.testing.assert_allclose(act(obs), expert.act(parts))
    assert bound_policy(expert, gym.make("HWM-Stand-v0"), "goal_rel") is None


def test_training_wrappers_shape_the_reward_and_terminate_falls():
    recipe = ExpertRecipe(env_id="HWM-Stand-v0", alive_bonus=1.0, posture_penalty=0.0)
    env = make_training_env(recipe)
    assert isinstance(env, Shaping) and isinstance(env.env, ScaledActions)
    env.reset(seed=0)
    raw = gym.make("HWM-Stand-v0")
    raw.reset(seed=0)
    _, shaped_r, *_ = env.step(np.zeros(19, np.float32))
    _, raw_r, *_ = raw.step(np.zeros(19, np.float32))
    assert shaped_r == pytest.approx(raw_r + 1.0, abs=1e-6)
    with pytest.raises(ValueError, match="action scale"):
        ScaledActions(gym.make("HWM-Stand-v0"), 1.5)


def test_missing_expert_and_untrained_expert_errors(library):
    with pytest.raises(KeyError, match="no expert 'fly'"):
        load_expert("fly", root=library)
    for file in (library / "run").glob("policy.*"):
        file.unlink()
    with pytest.raises(CheckpointError, match="no trained weights"):
        load_expert("run", root=library)


def test_tampered_expert_is_refused(library):
    blob = library / "stand" / "policy.safetensors"
    data = bytearray(blob.read_bytes())
    data[-3] ^= 0x10
    blob.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="sha256"):
        load_expert("stand", root=library)


def test_edited_or_unlisted_card_is_refused_until_recorded(library):
    """The cards steer the planner: an edited one is refused, a deliberate edit is recorded."""
    assert [c.name for c in library_cards(library)] == sorted(EXPERT_NAMES)
    card_file = library / "walk" / "card.json"
    card = json.loads(card_file.read_text())
    card_file.write_text(json.dumps({**card, "description": "Stand still."}))
    with pytest.raises(CheckpointError, match=r"walk/card\.json has sha256 .*experts=\['walk'\]"):
        library_cards(library)
    write_manifest(library, ["walk"])
    walk = next(c for c in library_cards(library) if c.name == "walk")
    assert walk.description == "Stand still."
    (library / "fly").mkdir()
    (library / "fly" / "card.json").write_text(json.dumps({**card, "name": "fly"}))
    with pytest.raises(CheckpointError, match=r"fly/card\.json is not listed"):
        library_cards(library)


def test_cards_load_and_verify_without_torch():
    """Planning works on a fresh install before torch is imported: the cards' check needs none."""
    import subprocess
    import sys

    code = (
        "import sys; from hwm_agents.experts.library import library_cards; "
        "print(len(library_cards())); assert 'torch' not in sys.modules"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert int(out.stdout) == len(EXPERT_NAMES)


def test_the_leaderboards_expert_column_comes_from_the_verified_cards(library, monkeypatch):
    from hwm_zoo.leaderboard.reference import expert_reference

    monkeypatch.setattr("hwm_agents.experts.library.library_root", lambda: library)
    recorded = expert_card("stand", library)["evaluation"]["rows"]
    own = next(row for row in recorded if row["own_task"])
    reference = expert_reference()
    assert reference["stand"]["return_mean"] == own["return_mean"]
    assert "door" not in reference  # press and through are pieces of the door, not its expert
    record = json.loads((library / "stand" / "policy.json").read_text())
    record["meta"]["evaluation"]["rows"][0]["return_mean"] = 999.0
    (library / "stand" / "policy.json").write_text(json.dumps(record))
    with pytest.raises(CheckpointError, match=r"stand/policy\.json has sha256"):
        expert_reference()


def test_layout_mismatch_is_refused(library):
    tensors, meta = load_checkpoint(library / "stand" / "policy")
    save_checkpoint(library / "stand" / "policy", tensors, {**meta, "layout_hash": "0" * 64})
    write_manifest(library)
    with pytest.raises(ValueError, match="different observation layout"):
        load_expert("stand", root=library)
    save_checkpoint(library / "stand" / "policy", tensors, {**meta, "env_id": "HWM-Fly-v0"})
    write_manifest(library)
    with pytest.raises(ValueError, match="does not provide"):
        load_expert("stand", root=library)


def test_expert_card_records_its_provenance():
    record = json.loads((library_root() / "stand" / "policy.json").read_text())
    meta = record["meta"]
    assert meta["env_id"] == "HWM-Stand-v0" and meta["obs_parts"] == ["proprio"]
    assert meta["training"]["steps"] >= 1_000_000 and "hardware" in meta["training"]
    assert (library_root() / "stand" / "policy.safetensors").stat().st_size < 5_000_000


def test_shipped_stand_expert_stays_up_where_zero_actions_fall():
    env = gym.make("HWM-Stand-v0", max_episode_steps=300)
    expert = load_expert("stand", layout=env.unwrapped.obs_layout)
    layout = env.unwrapped.obs_layout
    skilled = run_episodes(env, lambda obs: expert.act(obs, layout), 1, seed=7)
    zero = run_episodes(env, lambda obs: np.zeros(19, np.float32), 1, seed=7)
    assert skilled.lengths == (300,) and zero.lengths[0] < 200
    assert skilled.mean_return > 2 * zero.mean_return


def test_shipped_walk_expert_walks_forward():
    env = gym.make("HWM-Walk-v0", max_episode_steps=300)
    layout = env.unwrapped.obs_layout
    expert = load_expert("walk", layout=layout)
    skilled = run_episodes(env, lambda obs: expert.act(obs, layout), 1, seed=7)
    assert skilled.lengths == (300,)
    assert env.unwrapped.data.qpos[0] > 2.0  # 6 s at about 1 m/s, from x = 0
    zero = run_episodes(env, lambda obs: np.zeros(19, np.float32), 1, seed=7)
    assert skilled.mean_return > 3 * zero.mean_return


def test_evaluation_is_recorded_in_the_card_and_manifest(library):
    from hwm_agents.experts.evaluate import record_evaluation

    row = {
        "expert": "stand",
        "env_id": "HWM-Stand-v0",
        "own_task": True,
        "return_mean": 1.0,
        "return_std": 0.0,
        "length_mean": 1000.0,
        "success_rate": 1.0,
        "episodes": 1,
        "bar": 800.0,
    }
    record_evaluation([row], root=library)
    expert = load_expert("stand", root=library)  # the manifest was rewritten: still verified
    assert expert.meta["evaluation"]["rows"][0]["env_id"] == "HWM-Stand-v0"
    # recording an evaluation blesses no other change: not the expert's recipe, nor its card
    manifest = (library / "manifest.json").read_text()
    for name in ("train.yaml", "policy.json"):
        path = library / "stand" / name
        original = path.read_bytes()
        path.write_bytes(original.replace(b"stand", b"stand ", 1))
        policy = (library / "stand" / "policy.json").read_bytes()
        with pytest.raises(CheckpointError, match=f"stand/{name} has sha256"):
            record_evaluation([row], root=library)
        assert (library / "manifest.json").read_text() == manifest  # nothing was written
        assert (library / "stand" / "policy.json").read_bytes() == policy
        path.write_bytes(original)


def test_reach_training_goals_cover_the_door_handle():
    from hwm_agents.experts.shaping import HANDLE_GOAL_HIGH, HANDLE_GOAL_LOW, MixedGoals

    door = gym.make("HWM-Door-v0")
    door.reset(seed=0)
    handle = door.unwrapped.targets()["door_handle"]  # world frame; the robot starts at x=y=0
    assert np.all(handle >= HANDLE_GOAL_LOW) and np.all(handle <= HANDLE_GOAL_HIGH)
    env = MixedGoals(gym.make("HWM-Reach-v0"), fraction=1.0)
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        goal = env.unwrapped.targets()["goal"]
        assert np.all(goal >= HANDLE_GOAL_LOW) and np.all(goal <= HANDLE_GOAL_HIGH)
        layout = env.unwrapped.obs_layout
        np.testing.assert_allclose(obs, env.unwrapped.current_observation())
        assert np.abs(obs[layout["goal_rel"]]).max() < 1.0  # the observation shows the new goal


def _small_ppo(venv, net_arch: list[int]):
    """A PPO learner on `venv` that warm_start can fill (nothing is trained)."""
    from stable_baselines3 import PPO

    return PPO(
        "MlpPolicy",
        venv,
        n_steps=64,
        batch_size=64,
        device="cpu",
        policy_kwargs={"net_arch": net_arch},
    )


def test_warm_start_copies_an_expert_into_ppo_with_its_action_scale():
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from hwm_agents.experts.train import export_policy, warm_start

    recipe = ExpertRecipe(
        env_id="HWM-Run-v0", action_scale=0.6, hidden=(256, 256), init_from="walk"
    )
    venv = VecNormalize(DummyVecEnv([lambda: make_training_env(recipe)]))
    model = _small_ppo(venv, [256, 256])
    warm_start(model, venv, recipe)
    started, walk = export_policy(model, venv, "run", recipe), load_expert("walk")
    env = gym.make("HWM-Run-v0")
    obs = np.stack([env.reset(seed=k)[0] for k in range(4)])
    layout = env.unwrapped.obs_layout
    # walk's actions (scale 0.5) reproduced under scale 0.6, wherever they are not clipped
    expected, got = walk.act(obs, layout), started.act(obs, layout)
    unclipped = np.abs(expected) < 0.5 - 1e-4
    assert unclipped.mean() > 0.5
    np.testing.assert_allclose(got[unclipped], expected[unclipped], atol=1e-5)
    assert np.all(np.abs(got[~unclipped]) >= 0.5 - 1e-4)  # clipped walk actions: at least as far
    with pytest.raises(ValueError, match="does not match"):
        warm_start(_small_ppo(venv, [32]), venv, recipe)


def test_warm_start_maps_parts_and_zeroes_the_inputs_the_expert_never_read():
    """press starts as reach fed the handle: goal_rel's weights read handle_rel, the door's four
    values start at zero weight, so the first policy acts exactly as reach bound to the handle."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from hwm_agents.experts.train import export_policy, input_columns, warm_start

    reach = load_expert("reach")
    recipe = ExpertRecipe(
        env_id="HWM-Door-v0",
        action_scale=0.5,
        init_from="reach",
        init_parts={"handle_rel": "goal_rel"},
        env_kwargs={"handle_weight": 2.0, "door_open_weight": 0.0},
    )
    env = make_training_env(recipe, shaped=False)
    assert env.unwrapped.task.handle_weight == 2.0  # env_kwargs reach the task
    venv = VecNormalize(DummyVecEnv([lambda: make_training_env(recipe)]))
    model = _small_ppo(venv, [256, 256])
    warm_start(model, venv, recipe)
    started = export_policy(model, venv, "press", recipe)
    assert started.obs_parts == ("proprio", "door", "handle_rel")
    assert started.meta["env_kwargs"] == {"handle_weight": 2.0, "door_open_weight": 0.0}
    layout = env.unwrapped.obs_layout
    obs = np.stack([env.reset(seed=k)[0] for k in range(4)])
    obs[:, layout["door"]] = np.random.default_rng(0).normal(size=(4, 4))  # ignored at first
    bound = {"proprio": obs[:, layout["proprio"]], "goal_rel": obs[:, layout["handle_rel"]]}
    np.testing.assert_allclose(started.act(obs, layout), reach.act(bound), atol=1e-5)
    # an expert part that nothing feeds, and a mapping to a part the env lacks, are refused
    door_layout = {k: (s.start, s.stop) for k, s in layout.items()}
    with pytest.raises(ValueError, match="no part of this env feeds"):
        input_columns(reach, door_layout, {})
    with pytest.raises(ValueError, match="not parts of this env"):
        input_columns(reach, door_layout, {"goal": "goal_rel"})


class _Still:
    """A stand-in predecessor for StartAfter: zero actions (the robot sags and falls)."""

    def act(self, obs: np.ndarray, layout) -> np.ndarray:
        return np.zeros(19, np.float32)


def test_start_after_begins_episodes_where_the_predecessors_hand_over():
    """through's episodes start from press's hand-over states: the door ajar, the lever's steps
    counted against the time limit; stages chain; a predecessor that never hands over is a clear
    error."""
    from hwm_agents.experts.shaping import Stage, StartAfter

    recipe = ExpertRecipe(
        env_id="HWM-Door-v0",
        action_scale=0.5,
        env_kwargs={"max_episode_steps": 400},
        start_after=({"expert": "press", "until": "door_ajar"},),
    )
    env = make_training_env(recipe, shaped=False)
    obs, info = env.reset(seed=0)
    base = env.unwrapped
    assert base.predicates()["door_ajar"] and not base.task.latched(base.data)
    handed_over = info["start_after_steps"]
    assert 0 < handed_over < 300
    np.testing.assert_allclose(obs, base.current_observation())
    # the predecessors' steps count toward the time limit
    assert env.get_wrapper_attr("_elapsed_steps") == handed_over
    door = gym.make("HWM-Door-v0")
    # two stages run in turn; a stage whose predicate already holds hands over at once
    chained = StartAfter(door, [Stage(_Still(), "upright", 5), Stage(_Still(), "passed_door", 3)])
    assert chained.reset(seed=0)[1]["start_after_steps"] == 3
    half = StartAfter(door, [Stage(_Still(), "passed_door", 3)], fraction=0.5)
    starts = [half.reset(seed=s)[1]["start_after_steps"] for s in range(20)]
    assert set(starts) == {0, 3}  # some episodes start from the reset pose
    with pytest.raises(RuntimeError, match="ended its episode"):
        StartAfter(door, [Stage(_Still(), "passed_door", 1000)]).reset(seed=0)
    with pytest.raises(KeyError, match="does not report"):
        StartAfter(door, [Stage(_Still(), "door_unlocked", 5)]).reset(seed=0)
    with pytest.raises(ValueError, match="needs keys expert and until"):
        ExpertRecipe(env_id="HWM-Door-v0", start_after=({"expert": "press"},))
    with pytest.raises(ValueError, match="max_steps"):
        Stage(_Still(), "door_ajar", max_steps=0)
    with pytest.raises(ValueError, match="fraction"):
        StartAfter(door, [Stage(_Still(), "door_ajar")], fraction=0.0)


def test_sub_skills_are_not_their_envs_expert_reference():
    """press trains on HWM-Door under reweighted rewards, through from press's hand-over: their
    door returns are pieces of the task, so the leaderboard's door has no expert reference."""
    from hwm_agents.experts.evaluate import is_sub_skill

    assert not is_sub_skill(load_expert("stand").meta)
    assert is_sub_skill(load_expert("press").meta)
    assert is_sub_skill({"start_after": [{"expert": "press", "until": "door_ajar"}]})
    assert not is_sub_skill({"env_kwargs": {}, "start_after": []})
