"""hwm_agents.common: checkpoints, configs, the replay buffer, two-hot math, evaluation."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest
import torch

from hwm_agents.common.agent import ActionRescaler, check_box_env
from hwm_agents.common.buffer import EpisodeReplayBuffer
from hwm_agents.common.checkpoint import (
    CheckpointError,
    load_checkpoint,
    load_optimizer_state,
    optimizer_state,
    save_checkpoint,
)
from hwm_agents.common.config import ConfigError, from_dict, load_config, parse_overrides
from hwm_agents.common.device import resolve_device, seed_everything
from hwm_agents.common.evaluation import run_episodes
from hwm_agents.common.logging import CSVLogger
from hwm_agents.common.math import RunningScale, TwoHot, soft_ce, symexp, symlog

from helpers import SMALL_TDMPC2

# --- checkpoints ------------------------------------------------------------------------------


def test_checkpoint_round_trip(tmp_path):
    tensors = {"w": torch.randn(3, 4), "n": np.arange(5, dtype=np.int64)}
    json_path = save_checkpoint(tmp_path / "ckpt", tensors, {"step": 7, "name": "x"})
    assert json_path.name == "ckpt.json" and (tmp_path / "ckpt.safetensors").is_file()
    loaded, meta = load_checkpoint(tmp_path / "ckpt")
    assert meta == {"step": 7, "name": "x"}
    torch.testing.assert_close(loaded["w"], tensors["w"])
    assert loaded["n"].tolist() == [0, 1, 2, 3, 4]
    assert not list(tmp_path.glob(".*")), "temporary files must not be left behind"


def test_tampered_checkpoint_is_refused(tmp_path):
    save_checkpoint(tmp_path / "ckpt", {"w": torch.zeros(4)}, {})
    blob = tmp_path / "ckpt.safetensors"
    data = bytearray(blob.read_bytes())
    data[-1] ^= 0xFF
    blob.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="sha256"):
        load_checkpoint(tmp_path / "ckpt")


def test_checkpoint_errors_are_clear(tmp_path):
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(CheckpointError, match="not valid JSON"):
        load_checkpoint(tmp_path / "bad")
    (tmp_path / "other.json").write_text(json.dumps({"format": "pickle"}))
    with pytest.raises(CheckpointError, match="not an hwm-checkpoint"):
        load_checkpoint(tmp_path / "other")
    with pytest.raises(TypeError, match="not a tensor"):
        save_checkpoint(tmp_path / "x", {"a": [1, 2]}, {})


def test_saving_over_a_checkpoint_keeps_it_loadable(tmp_path):
    save_checkpoint(tmp_path / "c", {"w": torch.ones(2)}, {"v": 1})
    save_checkpoint(tmp_path / "c", {"w": torch.full((2,), 2.0)}, {"v": 2})
    tensors, meta = load_checkpoint(tmp_path / "c")
    assert meta["v"] == 2 and tensors["w"].tolist() == [2.0, 2.0]


def test_optimizer_state_round_trip(tmp_path):
    net = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    net(torch.randn(4, 3)).sum().backward()
    opt.step()
    tensors, meta = optimizer_state("opt", opt)
    save_checkpoint(tmp_path / "o", tensors, {"opt": meta})
    loaded, record = load_checkpoint(tmp_path / "o")
    fresh = torch.optim.Adam(net.parameters(), lr=1e-3)
    load_optimizer_state("opt", fresh, loaded, record["opt"])
    for a, b in zip(opt.state.values(), fresh.state.values(), strict=True):
        torch.testing.assert_close(a["exp_avg"], b["exp_avg"])
        torch.testing.assert_close(a["step"], b["step"])


# --- configs ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Cfg:
    lr: float = 1e-3
    steps: int = 10
    name: str = "a"
    flag: bool = False
    hidden: tuple[int, ...] = (4, 4)
    optional: int | None = None
    weights: dict[str, float] = dataclasses.field(default_factory=dict)


def test_config_validation_names_the_key():
    assert from_dict(_Cfg, {"lr": 1, "hidden": [8]}) == _Cfg(lr=1.0, hidden=(8,))
    with pytest.raises(ConfigError, match=r"unknown config key 'lrr'.*did you mean lr"):
        from_dict(_Cfg, {"lrr": 0.1})
    with pytest.raises(ConfigError, match="'steps': expected an integer"):
        from_dict(_Cfg, {"steps": 1.5})
    with pytest.raises(ConfigError, match="'flag': expected true/false"):
        from_dict(_Cfg, {"flag": "yes"})
    with pytest.raises(ConfigError, match="'optional'"):
        from_dict(_Cfg, {"optional": "x"})
    assert from_dict(_Cfg, {"optional": None}).optional is None
    assert from_dict(_Cfg, {"weights": {"a": 1}}).weights == {"a": 1.0}  # int widened
    with pytest.raises(ConfigError, match="'weights': expected a mapping"):
        from_dict(_Cfg, {"weights": [1.0]})
    with pytest.raises(ConfigError, match=r"'weights\.a': expected a number"):
        from_dict(_Cfg, {"weights": {"a": "heavy"}})


def test_yaml_and_overrides(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("lr: 0.01\nsteps: 5\n")
    cfg = load_config(_Cfg, path, ["steps=7", "flag=true", "hidden=[2, 3]"])
    assert cfg == _Cfg(lr=0.01, steps=7, flag=True, hidden=(2, 3))
    with pytest.raises(ConfigError, match="not key=value"):
        parse_overrides(["steps"])
    with pytest.raises(FileNotFoundError):
        load_config(_Cfg, tmp_path / "missing.yaml")


# --- replay buffer ----------------------------------------------------------------------------


def _fill(buffer: EpisodeReplayBuffer, lengths: list[int], terminated_last: bool = True) -> None:
    """Episodes whose obs encode (episode, step) so samples can be checked."""
    for ep, length in enumerate(lengths):
        buffer.start_episode(np.array([ep, 0], np.float32))
        for t in range(length):
            last = t == length - 1
            buffer.add(
                np.array([t], np.float32),
                float(t),
                last and terminated_last,
                np.array([ep, t + 1], np.float32),
            )
        if not terminated_last:
            buffer.end_episode()


def test_buffer_never_samples_across_episodes():
    buffer = EpisodeReplayBuffer(1000, 2, 1)
    _fill(buffer, [3, 10, 2, 7])
    batch = buffer.sample(512, 3, np.random.default_rng(0))
    assert batch.obs.shape == (4, 512, 2) and batch.actions.shape == (3, 512, 1)
    episodes = batch.obs[..., 0]
    assert np.all(episodes == episodes[0]), "a sub-trajectory crossed an episode boundary"
    steps = batch.obs[..., 1]
    assert np.all(np.diff(steps, axis=0) == 1)
    np.testing.assert_array_equal(batch.actions[..., 0], steps[:-1])
    assert not np.isnan(batch.actions).any() and not np.isnan(batch.rewards).any()
    # the 2-step episode can never be sampled with horizon 3
    assert 2 not in set(episodes[0].tolist())
    # terminated only on an episode's last transition
    last = batch.terminated.astype(bool)
    lengths = np.array([3, 10, 2, 7])[episodes[0].astype(int)]
    np.testing.assert_array_equal(last, steps[1:] == lengths)


def test_buffer_by_episode_draws_finished_episodes_alike_then_a_window():
    """The official buffer's sampling: each finished episode with a window is equally likely,
    whatever its length; the episode in progress is left out while another has a window."""
    buffer = EpisodeReplayBuffer(1000, 2, 1)
    _fill(buffer, [4, 40, 2, 16])  # windows of 3 steps: 2, 38, 0, 14
    buffer.start_episode(np.array([4, 0], np.float32))
    for t in range(30):  # an open fifth episode with 28 windows
        buffer.add(np.array([t], np.float32), 0.0, False, np.array([4, t + 1], np.float32))
    rng = np.random.default_rng(0)
    batch = buffer.sample(6000, 3, rng, by_episode=True)
    episodes = batch.obs[0, :, 0].astype(int)
    assert set(episodes.tolist()) == {0, 1, 3}
    np.testing.assert_allclose(
        np.bincount(episodes, minlength=4)[[0, 1, 3]] / 6000, 1 / 3, atol=0.03
    )
    assert np.all(batch.obs[..., 0] == batch.obs[0, :, 0])
    assert np.all(np.diff(batch.obs[..., 1], axis=0) == 1)
    starts = batch.obs[0, episodes == 1, 1]  # inside an episode, every window alike
    assert starts.min() == 0 and starts.max() == 37 and abs(starts.mean() - 18.5) < 1.5
    uniform = buffer.sample(6000, 3, rng).obs[0, :, 0].astype(int)  # the default: by window
    assert np.mean(uniform == 0) < 0.05 and np.mean(uniform == 4) > 0.25
    only_open = EpisodeReplayBuffer(100, 2, 1)
    only_open.start_episode(np.zeros(2, np.float32))
    for _ in range(5):
        only_open.add(np.zeros(1, np.float32), 0.0, False, np.zeros(2, np.float32))
    assert only_open.sample(8, 3, rng, by_episode=True).obs.shape == (4, 8, 2)


def test_buffer_by_episode_after_the_ring_wraps():
    buffer = EpisodeReplayBuffer(25, 2, 1)
    _fill(buffer, [9, 9, 9, 9])  # 40 rows into 25: episode 1 is cut at its start
    batch = buffer.sample(3000, 4, np.random.default_rng(3), by_episode=True)
    episodes = batch.obs[0, :, 0].astype(int)
    assert set(episodes.tolist()) == {1, 2, 3} and np.all(batch.obs[..., 0] == episodes)
    assert np.all(np.diff(batch.obs[..., 1], axis=0) == 1)
    np.testing.assert_allclose(np.bincount(episodes)[1:] / 3000, 1 / 3, atol=0.04)


def test_buffer_keeps_truncation_apart_from_termination():
    buffer = EpisodeReplayBuffer(100, 2, 1)
    _fill(buffer, [5, 5], terminated_last=False)
    batch = buffer.sample(64, 2, np.random.default_rng(1))
    assert batch.terminated.sum() == 0


def test_buffer_ring_wraps_without_crossing_the_write_head():
    buffer = EpisodeReplayBuffer(25, 2, 1)
    _fill(buffer, [9, 9, 9, 9])  # 40 rows into 25
    assert buffer.size == 25
    batch = buffer.sample(256, 4, np.random.default_rng(2))
    assert np.all(batch.obs[..., 0] == batch.obs[0, :, 0])
    assert np.all(np.diff(batch.obs[..., 1], axis=0) == 1)
    assert buffer.transitions == 36 and buffer.episodes == 4


def test_buffer_state_round_trip_keeps_transitions_and_extras():
    buffer = EpisodeReplayBuffer(50, 2, 1, extras={"a_ref": 1})
    buffer.start_episode(np.zeros(2))
    for t in range(10):
        buffer.add(np.array([t]), 1.0, False, np.array([0, t + 1]), a_ref=np.array([2 * t]))
    arrays, meta = buffer.state()
    other = EpisodeReplayBuffer(50, 2, 1, extras={"a_ref": 1})
    other.load_state(arrays, meta)
    a = buffer.sample(8, 3, np.random.default_rng(3))
    b = other.sample(8, 3, np.random.default_rng(3))
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(b.extras["a_ref"], 2 * b.actions)
    np.testing.assert_array_equal(b.next_extras["a_ref"][:-1], b.extras["a_ref"][1:])


def test_next_extras_are_the_next_observations_and_nan_at_an_episode_end():
    buffer = EpisodeReplayBuffer(50, 2, 1, extras={"a_ref": 1})
    buffer.start_episode(np.zeros(2))
    for t in range(4):  # rows 0..4, row 4 the final observation (no action, no extras)
        buffer.add(np.array([t]), 1.0, t == 3, np.array([0, t + 1]), a_ref=np.array([10 + t]))
    batch = buffer.sample(64, 2, np.random.default_rng(0))
    start = batch.obs[0, :, 1]  # the row index each sub-trajectory starts at
    for t in range(2):
        row = start + t + 1
        expected = np.where(row < 4, 10 + row, np.nan)
        np.testing.assert_array_equal(batch.next_extras["a_ref"][t, :, 0], expected)
    assert set(start) == {0, 1, 2}  # the one ending at the final row is sampled too
    # obs 2 + action 1 + reward + terminated + extra 1 (float32) + episode id + step (int64)
    assert buffer.bytes_per_transition == 4 * (2 + 1 + 1 + 1 + 1) + 16


def test_buffer_validates_input():
    buffer = EpisodeReplayBuffer(10, 2, 1)
    with pytest.raises(RuntimeError, match="start_episode"):
        buffer.add(np.zeros(1), 0.0, False, np.zeros(2))
    with pytest.raises(ValueError, match="shape"):
        buffer.start_episode(np.zeros(3))
    buffer.start_episode(np.zeros(2))
    with pytest.raises(ValueError, match="no sub-trajectory"):
        buffer.sample(4, 3, np.random.default_rng(0))
    with pytest.raises(ValueError, match="extras"):
        buffer.add(np.zeros(1), 0.0, False, np.zeros(2), a_ref=np.zeros(1))


# --- math -------------------------------------------------------------------------------------


def test_symlog_symexp_are_inverse():
    x = torch.tensor([-1e4, -3.0, -0.5, 0.0, 0.5, 3.0, 1e4])
    torch.testing.assert_close(symexp(symlog(x)), x)
    assert symlog(torch.tensor(np.e - 1)).item() == pytest.approx(1.0)


@pytest.mark.parametrize(("bins", "low", "high"), [(101, -10.0, 10.0), (255, -20.0, 20.0)])
def test_two_hot_round_trip(bins, low, high):
    two_hot = TwoHot(bins, low, high)
    x = torch.tensor([-500.0, -7.3, -1.0, 0.0, 0.25, 2.0, 123.4, 5000.0])
    encoded = two_hot.encode(x)
    assert encoded.shape == (8, bins)
    torch.testing.assert_close(encoded.sum(-1), torch.ones(8))
    assert ((encoded > 0).sum(-1) <= 2).all()
    # decoding the log of a two-hot target recovers the value (softmax(log p) = p)
    decoded = two_hot.decode(torch.log(encoded + 1e-30))
    torch.testing.assert_close(decoded, x, rtol=1e-4, atol=1e-4)
    # beyond the range the target clamps to the last bin
    assert two_hot.encode(torch.tensor([1e12]))[0, -1] == 1.0
    assert soft_ce(torch.log(encoded + 1e-30), encoded).max() < 0.7


def test_running_scale_tracks_the_percentile_spread():
    scale = RunningScale(0.5, "cpu")
    x = torch.linspace(0.0, 100.0, 101)  # P95 - P5 = 90
    scale.update(x)
    assert scale.value.item() == pytest.approx(0.5 * 1.0 + 0.5 * 90.0)
    scale.update(torch.zeros(10))  # spread 0 counts as 1
    assert scale.value.item() == pytest.approx(0.5 * 45.5 + 0.5 * 1.0)


def test_two_hot_rejects_bad_grid():
    with pytest.raises(ValueError):
        TwoHot(1, -1.0, 1.0)
    with pytest.raises(ValueError):
        TwoHot(10, 1.0, -1.0)


# --- agent helpers, evaluation, device --------------------------------------------------------


def test_action_rescaler_round_trip():
    space = gym.spaces.Box(np.array([-2.0, 0.0], np.float32), np.array([2.0, 1.0], np.float32))
    rescale = ActionRescaler(space)
    np.testing.assert_allclose(rescale.to_env(np.array([-1.0, 1.0])), [-2.0, 1.0])
    np.testing.assert_allclose(rescale.to_env(np.array([5.0, -5.0])), [2.0, 0.0])
    a = np.array([0.3, -0.4], np.float32)
    np.testing.assert_allclose(rescale.from_env(rescale.to_env(a)), a, atol=1e-6)


def test_check_box_env_refuses_unsupported_spaces():
    assert check_box_env(gym.make("Pendulum-v1")) == (3, 1)
    with pytest.raises(TypeError, match="Box action"):
        check_box_env(gym.make("CartPole-v1"))


@pytest.mark.parametrize("agent_name", ["tdmpc2", "dreamerv3", "ppo", "sac"])
def test_every_agent_refuses_a_wrong_or_non_finite_observation(agent_name):
    """Planning zeroes NaNs and the RSSM filters them into a plausible-looking action: every
    agent checks the observation first (`check_observation`)."""
    from hwm_agents.registry import agent_class

    small = {"tdmpc2": SMALL_TDMPC2, "dreamerv3": {"preset": "tiny"}}
    agent = agent_class(agent_name)(gym.make("Pendulum-v1"), **small.get(agent_name, {}))
    assert agent.act(np.zeros(3)).shape == (1,)
    for obs, message in [(np.zeros(4), r"obs has shape \(4,\)"), ([0.0, np.nan, 1.0], "NaN")]:
        with pytest.raises(ValueError, match=message):
            agent.act(obs)


def test_run_episodes_counts_returns_lengths_and_successes():
    env = gym.make("Pendulum-v1", max_episode_steps=20)
    result = run_episodes(env, lambda obs: np.zeros(1, np.float32), 3, seed=5)
    assert result.lengths == (20, 20, 20) and result.successes == (False, False, False)
    by_hand = []  # episode k is seeded seed + k, its return the sum of its rewards
    for k in range(3):
        env.reset(seed=5 + k)
        by_hand.append(sum(float(env.step(np.zeros(1, np.float32))[1]) for _ in range(20)))
    assert result.returns == pytest.approx(by_hand)
    assert len(set(result.returns)) == 3  # three different starts
    returns, successes = result  # the protocol's `returns, successes = agent.evaluate(...)`
    assert (returns, successes) == (result.returns, result.successes)
    with pytest.raises(ValueError, match="episodes"):
        run_episodes(env, lambda obs: np.zeros(1), 0)


def test_device_and_seed_validation():
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type in ("cpu", "cuda")
    with pytest.raises(ValueError, match="device"):
        resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA"):
            resolve_device("cuda")
    with pytest.raises(ValueError, match="seed"):
        seed_everything(-1)


def test_truncate_log_drops_rows_past_the_checkpoint(tmp_path):
    from hwm_agents.common.logging import truncate_log

    logger = CSVLogger(tmp_path / "log.csv")
    for step in (100, 200, 300):
        logger.log({"step": step, "return": 1.0})
    assert truncate_log(tmp_path / "log.csv", 200) == 1
    assert (tmp_path / "log.csv").read_text().splitlines() == ["step,return", "100,1", "200,1"]
    assert truncate_log(tmp_path / "missing.csv", 0) == 0


def test_replace_last_row_rewrites_only_the_last_row(tmp_path):
    from hwm_agents.common.logging import last_row, replace_last_row

    path = tmp_path / "eval.csv"
    logger = CSVLogger(path)
    for step in (0, 100):
        logger.log({"step": step, "return": 1.0, "episodes": 3})
    replaced = replace_last_row(path, {"step": 100, "return": 2.25, "episodes": 10})
    assert replaced == {"step": "100", "return": "1", "episodes": "3"}
    assert path.read_text().splitlines() == ["step,return,episodes", "0,1,3", "100,2.25,10"]
    assert last_row(path) == {"step": "100", "return": "2.25", "episodes": "10"}
    with pytest.raises(ValueError, match="not in its header"):
        replace_last_row(path, {"step": 100, "loss": 0.0})
    assert last_row(path)["episodes"] == "10"  # refused: nothing changed
    (tmp_path / "empty.csv").write_text("step,return\n")
    with pytest.raises(ValueError, match="no row to replace"):
        replace_last_row(tmp_path / "empty.csv", {"step": 0})
    assert last_row(tmp_path / "empty.csv") is None and last_row(tmp_path / "none.csv") is None


def test_csv_logger_appends_with_a_fixed_header(tmp_path):
    logger = CSVLogger(tmp_path / "log.csv")
    logger.log({"step": 1, "return": 0.5})
    CSVLogger(tmp_path / "log.csv").log({"step": 2, "return": 1.5})
    assert (tmp_path / "log.csv").read_text().splitlines() == ["step,return", "1,0.5", "2,1.5"]
    with pytest.raises(ValueError, match="not in its header"):
        logger.log({"step": 3, "other": 1})


def test_agents_import_lazily_from_the_package():
    import subprocess
    import sys

    code = (
        "import sys, hwm_agents; assert 'torch' not in sys.modules; "
        "from hwm_agents import TDMPC2, DreamerV3, SB3PPO, SB3SAC; print(TDMPC2.KIND)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "tdmpc2"


def test_git_commit_is_dirty_for_code_changes_but_not_for_result_files(tmp_path):
    import subprocess

    from hwm_agents.common.provenance import git_commit

    def git(*args: str) -> None:
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    (tmp_path / "zoo" / "results").mkdir(parents=True)
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "zoo" / "results" / "eval.csv").write_text("step\n")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "init")
    git_commit.cache_clear()
    clean = git_commit(tmp_path)
    assert len(clean) == 40 and not clean.endswith("-dirty")
    (tmp_path / "zoo" / "results" / "eval.csv").write_text("step\n0\n")  # a running job
    git_commit.cache_clear()
    assert git_commit(tmp_path) == clean
    (tmp_path / "code.py").write_text("x = 2\n")
    git_commit.cache_clear()
    assert git_commit(tmp_path) == clean + "-dirty"
    git_commit.cache_clear()
