"""Bad input to the envs fails early and clearly, and what the envs declare holds.

Registration cannot swap a task, constructor constants are checked when the env is built, the
instruction observation stays inside its space, a bad camera is refused, a physics blow-up keeps
the info keys, `step` needs a `reset`, `tolerance` matches dm_control on non-finite input, and the
documented solver caps are the model's and do not bind.
"""

import inspect
import math
import pickle
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import hwm_envs
from hwm_envs.base import HWMEnv
from hwm_envs.instructions import DEFAULT_INSTRUCTIONS, PARAPHRASES
from hwm_envs.registration import TASKS
from hwm_envs.rewards import _SIGMOIDS, tolerance
from hwm_envs.tasks.stand import Stand
from hwm_envs.wrappers import MAX_INSTRUCTION_LENGTH, InstructionObservation

ENV_IDS = list(hwm_envs.ENV_IDS)
DOCS = Path(__file__).resolve().parents[1] / "docs" / "environments.md"
ZERO_ACTION = np.zeros(19, dtype=np.float32)


# --- registration ------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_task_name_keyword_cannot_swap_the_task(env_id):
    task = hwm_envs.ENV_IDS[env_id][0]
    other = "door" if task != "door" else "walk"
    with pytest.raises(TypeError, match=rf"always builds the '{task}' task.*task_name='{other}'"):
        gym.make(env_id, task_name=other)
    env = gym.make(env_id)
    assert env.unwrapped.task.name == task


def test_every_task_has_a_string_entry_point_and_the_spec_round_trips():
    assert sorted(task for task, _ in hwm_envs.ENV_IDS.values()) == sorted(TASKS)
    env = gym.make("HWM-Walk-v0", move_speed=2.0)
    spec = env.spec
    assert spec.entry_point == "hwm_envs.registration:make_walk_env"
    assert spec.kwargs == {"move_speed": 2.0}
    assert gym.spec("HWM-Walk-v0").to_json()  # a callable entry point would refuse JSON
    for copy in (
        pickle.loads(pickle.dumps(spec)),
        gym.envs.registration.EnvSpec.from_json(spec.to_json()),
    ):
        rebuilt = gym.make(copy)
        assert rebuilt.unwrapped.task.name == "walk" and rebuilt.unwrapped.task.move_speed == 2.0


# --- constructor constants ---------------------------------------------------------------------

VECTOR_PARAMETERS = {"goal_low", "goal_high"}


def _task_parameters():
    for env_id in ENV_IDS:
        task_cls = TASKS[hwm_envs.ENV_IDS[env_id][0]]
        for name in inspect.signature(task_cls.__init__).parameters:
            if name != "self":
                yield env_id, name


@pytest.mark.parametrize("env_id, name", list(_task_parameters()))
def test_every_task_constant_rejects_nan_and_bool(env_id, name):
    if name in VECTOR_PARAMETERS:
        nan, boolean, exc = (math.nan, 0.0, 1.0), "xyz", ValueError
    else:
        nan, boolean, exc = math.nan, True, TypeError
    with pytest.raises(ValueError, match=rf"{name} must .*nan"):
        gym.make(env_id, **{name: nan})
    with pytest.raises(exc, match=name):
        gym.make(env_id, **{name: boolean})


@pytest.mark.parametrize(
    "env_id, kwargs, exc, match",
    [
        ("HWM-Walk-v0", {"move_speed": math.nan}, ValueError, "move_speed must be finite and > 0"),
        ("HWM-Run-v0", {"move_speed": -1.0}, ValueError, "move_speed must be finite and > 0"),
        ("HWM-Door-v0", {"passage_weight": math.nan}, ValueError, "passage_weight"),
        ("HWM-Door-v0", {"stand_weight": -0.1}, ValueError, "stand_weight must be finite and >= 0"),
        ("HWM-Door-v0", {"near_handle_distance": 0}, ValueError, "near_handle_distance"),
        ("HWM-Door-v0", {"latch_angle": "0.5"}, TypeError, "latch_angle must be a real number"),
        ("HWM-Door-v0", {"door_open_angle": math.inf}, ValueError, "door_open_angle"),
        ("HWM-Stand-v0", {"stand_height": -1}, ValueError, "stand_height must be finite and > 0"),
        (
            "HWM-Stand-v0",
            {"upright_margin": -1},
            ValueError,
            "upright_margin must be finite and >= 0",
        ),
        ("HWM-Stand-v0", {"dont_move_margin": -2}, ValueError, "dont_move_margin"),
        ("HWM-Stand-v0", {"termination_height": math.nan}, ValueError, "termination_height"),
        ("HWM-Reach-v0", {"goal_low": (math.nan, 0, 0)}, ValueError, "goal_low must be 3 finite"),
        ("HWM-Reach-v0", {"goal_high": (2.0, 2.0)}, ValueError, "goal_high must be 3 finite"),
        ("HWM-Reach-v0", {"goal_distance": -1}, ValueError, "goal_distance must be finite and > 0"),
        ("HWM-Reach-v0", {"velocity_weight": math.inf}, ValueError, "velocity_weight"),
        ("HWM-Walk-v0", {"reset_noise_scale": True}, TypeError, "reset_noise_scale"),
    ],
)
def test_bad_constants_fail_at_construction_naming_the_parameter(env_id, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        gym.make(env_id, **kwargs)


def test_valid_constants_are_kept_as_floats():
    # The press expert's recipe zeroes two weights: zero is a valid weight.
    door = gym.make("HWM-Door-v0", door_open_weight=0, passage_weight=0.0, proximity_height=-0.5)
    task = door.unwrapped.task
    assert task.door_open_weight == 0.0 and isinstance(task.door_open_weight, float)
    assert task.proximity_height == -0.5
    walk = gym.make("HWM-Walk-v0", move_speed=np.float32(2), reset_noise_scale=0)
    assert type(walk.unwrapped.task.move_speed) is float and walk.unwrapped.reset_noise_scale == 0
    reach = gym.make("HWM-Reach-v0", goal_low=(0, 0, 1), goal_high=np.array([0, 0, 1]))
    reach.reset(seed=0)
    np.testing.assert_array_equal(reach.unwrapped.targets()["goal"], [0.0, 0.0, 1.0])


# --- the instruction observation ---------------------------------------------------------------


@pytest.mark.parametrize(
    "text", ["Öffne die Tür", "Open the door.\nThen walk.", "x" * (MAX_INSTRUCTION_LENGTH + 1)]
)
def test_an_instruction_outside_the_text_space_is_refused_before_the_reset(text):
    env = InstructionObservation(gym.make("HWM-Door-v0"))
    obs, _ = env.reset(seed=0)
    state = env.unwrapped.data.qpos.copy()
    with pytest.raises(ValueError, match=r"outside the observation space Text\(1 to 256 printable"):
        env.reset(seed=1, options={"instruction": text})
    assert env.unwrapped.instruction == DEFAULT_INSTRUCTIONS["door"]  # the env was not reset
    np.testing.assert_array_equal(env.unwrapped.data.qpos, state)
    # With an embedding any text goes: the space is a Box.
    embedded = InstructionObservation(gym.make("HWM-Door-v0"), embed=lambda s: np.ones(4))
    obs, _ = embedded.reset(options={"instruction": text})
    assert embedded.observation_space.contains(obs)


def test_every_text_observation_lies_in_the_space():
    env = InstructionObservation(gym.make("HWM-Door-v0"))
    space = env.observation_space["instruction"]
    for text in (*DEFAULT_INSTRUCTIONS.values(), *(p for ps in PARAPHRASES.values() for p in ps)):
        assert space.contains(text), text
    obs, _ = env.reset(options={"instruction": "~" * MAX_INSTRUCTION_LENGTH})
    assert env.observation_space.contains(obs)
    env.unwrapped.instruction = "Geh durch die Tür"  # set behind the wrapper's back
    with pytest.raises(ValueError, match="'ü'"):
        env.step(ZERO_ACTION)


# --- the env -----------------------------------------------------------------------------------


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_an_unknown_camera_is_refused_naming_the_cameras(render_mode):
    with pytest.raises(ValueError, match=r"camera_name must be one of .*\['track'\], got 'top'"):
        gym.make("HWM-Walk-v0", camera_name="top", render_mode=render_mode)


@pytest.mark.parametrize("env_id", ["HWM-Walk-v0", "HWM-Door-v0", "HWM-Reach-v0"])
def test_a_physics_blow_up_reports_the_keys_of_a_normal_step(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    _, _, _, _, normal = env.step(ZERO_ACTION)
    env.reset(seed=0)
    env.unwrapped.data.qvel[:] = 1e12  # on the episode's first step
    _, reward, terminated, _, info = env.step(ZERO_ACTION)
    assert terminated and reward == 0.0 and "physics_error" in info
    assert set(info) == set(normal) | {"physics_error"}
    terms = set(normal) - {"instruction", "is_success"}
    assert terms and all(info[name] == 0.0 for name in terms)


def test_step_before_reset_raises_reset_needed():
    env = HWMEnv(Stand())
    with pytest.raises(ResetNeeded, match=r"call reset\(\) before step\(\)"):
        env.step(ZERO_ACTION)
    env.reset(seed=0)
    assert not env.step(ZERO_ACTION)[2]


def test_documented_solver_caps_are_the_model_s_and_do_not_bind():
    docs = DOCS.read_text()
    for env_id in ("HWM-Stand-v0", "HWM-Door-v0"):
        base = gym.make(env_id).unwrapped
        opt = base.model.opt
        assert f"`iterations={opt.iterations}`" in docs
        assert f"`ls_iterations={opt.ls_iterations}`" in docs
        base.reset(seed=0)
        rng, worst = np.random.default_rng(0), 0
        for _ in range(60):
            base.data.ctrl[:] = base.robot.action_to_ctrl(rng.uniform(-1, 1, 19))
            for _ in range(base.frame_skip):
                mujoco.mj_step(base.model, base.data)
                worst = max(worst, int(base.data.solver_niter.max()))
        assert 0 < worst < opt.iterations / 2, worst


# --- tolerance on non-finite input -------------------------------------------------------------

# dm_control returns 0 for NaN where its sigmoid is "1 - s where |s| < 1, else 0", NaN elsewhere.
NAN_GIVES_ZERO = {"linear", "quadratic", "cosine"}


@pytest.mark.parametrize("kind", _SIGMOIDS)
def test_tolerance_matches_dm_control_on_non_finite_input(kind):
    def both(x, bounds, margin=1.0):
        with np.errstate(invalid="ignore"):  # inf - inf, cos(nan): numpy warns, as in dm_control
            scalar = tolerance(x, bounds, margin, kind, 0.1)
            array = tolerance(np.array([x]), bounds, margin, kind, 0.1)
        return scalar, float(array[0])

    for bounds in ((0.0, 0.0), (1.0, math.inf), (-math.inf, math.inf)):
        for value in both(math.nan, bounds):
            assert value == 0.0 if kind in NAN_GIVES_ZERO else math.isnan(value)
        assert both(math.nan, bounds, margin=0.0) == (0.0, 0.0)
    for x, bounds in ((math.inf, (1.0, math.inf)), (-math.inf, (-math.inf, 0.0))):
        assert both(x, bounds) == (1.0, 1.0)  # on an infinite bound: inside
        assert both(x, bounds, margin=0.0) == (1.0, 1.0)
        assert both(-x, bounds) == (0.0, 0.0)  # infinitely far outside
    with pytest.raises(ValueError, match="margin must be non-negative, got nan"):
        tolerance(0.0, margin=math.nan)
