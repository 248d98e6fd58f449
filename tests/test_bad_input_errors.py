"""Bad input (malformed YAML, corrupt records and checkpoints, a changed recipe on resume) is a
one-line error naming the file or value, never a traceback."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import gymnasium as gym
import pytest
import torch

from hwm_agents.common.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from hwm_agents.common.config import ConfigError, load_config, load_yaml, parse_overrides
from hwm_zoo.cli import main


@dataclasses.dataclass(frozen=True)
class _Cfg:
    lr: float = 1e-3
    steps: int = 10
    name: str = "a"


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err


# --- malformed YAML ------------------------------------------------------------------------
def test_malformed_yaml_is_a_config_error_naming_the_override_or_file(tmp_path):
    with pytest.raises(ConfigError, match=r"override 'lr=\[1,'.*not valid YAML.*column 4"):
        parse_overrides(["lr=[1,"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("agents: [ppo\n")
    with pytest.raises(
        ConfigError, match=rf"config file {re.escape(str(bad))} is not valid YAML.*line 2"
    ):
        load_yaml(bad)


def test_malformed_yaml_on_the_command_line_exits_2_with_one_line(tmp_path, capsys):
    out = tmp_path / "x"
    train = ["train", "ppo", "Pendulum-v1", "--steps", "10", "--out", str(out)]
    assert main([*train, "--set", "learning_rate=[1,"]) == 2
    assert "hwm-zoo train: error: override 'learning_rate=[1,'" in _one_line_error(capsys)
    run = tmp_path / "run"
    expert = ["train-expert", "stand", "--no-publish", "--run-dir", str(run)]
    assert main([*expert, "--set", "hidden=[16"]) == 2
    assert "hwm-zoo train-expert: error: override 'hidden=[16'" in _one_line_error(capsys)
    preset = tmp_path / "bad.yaml"
    preset.write_text("agents: [ppo\n")
    assert main(["leaderboard", "--preset", str(preset), "--out", str(out), "--status"]) == 2
    assert f"config file {preset} is not valid YAML" in _one_line_error(capsys)


# --- numbers in exponent notation --------------------------------------------------------
def test_exponent_notation_reads_as_a_number(tmp_path):
    assert parse_overrides(["lr=3e-4", "b=1E5", "c=-2e-3", "d=[1e-3, 2]"]) == {
        "lr": 3e-4,
        "b": 1e5,
        "c": -2e-3,
        "d": [1e-3, 2],
    }
    assert load_config(_Cfg, overrides=["lr=3e-4"]).lr == 3e-4
    path = tmp_path / "c.yaml"
    path.write_text("lr: 3e-4\n")
    assert load_config(_Cfg, path).lr == 3e-4
    # names and words stay strings: only digits with an exponent become numbers
    assert parse_overrides(["a=nan", "b=inf", "c=e5", "d=1e", "e=lin_3e-4"]) == {
        "a": "nan",
        "b": "inf",
        "c": "e5",
        "d": "1e",
        "e": "lin_3e-4",
    }
    # an integer field still refuses a float, and says how to write it
    with pytest.raises(ConfigError, match=r"'steps': expected an integer, got 100000\.0 \(write"):
        load_config(_Cfg, overrides=["steps=1e5"])


# --- a corrupt result.json ---------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "shown"),
    [('{"agent": "ppo", ', "invalid JSON"), ("[1, 2]", "a JSON list"), ('{"overrides": 3}', "3")],
)
def test_a_corrupt_job_record_is_a_leaderboard_error_naming_the_file(tmp_path, capsys, text, shown):
    from hwm_zoo.job_identity import JobRecordError, read_job_record
    from hwm_zoo.leaderboard import load_preset, plan_jobs
    from hwm_zoo.leaderboard.config import LeaderboardError

    preset = tmp_path / "mine.yaml"
    preset.write_text("agents: [ppo]\ntasks: [stand]\nsteps: 2000\neval_every: 1000\n")
    out = tmp_path / "out"
    (job,) = plan_jobs(load_preset(str(preset)), out)
    assert job.record() is None and read_job_record(job.folder / "result.json") is None
    job.folder.mkdir(parents=True)
    record = job.folder / "result.json"
    record.write_text(text)
    with pytest.raises(
        JobRecordError, match=rf"{re.escape(str(record))}: not a job record: .*{shown}"
    ):
        read_job_record(record)
    with pytest.raises(LeaderboardError, match=rf"{re.escape(str(record))}: not a job record"):
        job.record()
    assert main(["leaderboard", "--preset", str(preset), "--out", str(out), "--status"]) == 2
    assert f"{record}: not a job record" in _one_line_error(capsys)


def test_train_refuses_a_corrupt_job_record_naming_the_file(tmp_path, capsys):
    out = tmp_path / "job"
    out.mkdir()
    (out / "result.json").write_text("[1, 2]")
    assert main(["train", "ppo", "Pendulum-v1", "--steps", "64", "--out", str(out)]) == 2
    assert f"{out / 'result.json'}: not a job record" in _one_line_error(capsys)
    assert (out / "result.json").read_text() == "[1, 2]"


@pytest.mark.parametrize("agent", ["tdmpc2", "ppo"])
def test_a_seed_past_what_numpy_and_torch_take_is_refused_up_front(tmp_path, capsys, agent):
    out = tmp_path / agent
    args = ["train", agent, "Pendulum-v1", "--steps", "64", "--out", str(out)]
    assert main([*args, "--seed", str(2**32)]) == 2
    assert f"seed must be an integer in [0, 2**32), got {2**32}" in _one_line_error(capsys)
    assert not out.exists()


# --- a changed recipe on resume ----------------------------------------------------------
def test_resuming_with_another_network_is_refused_before_ppo_is_built(
    tmp_path, capsys, monkeypatch
):
    from hwm_agents.common.config import to_dict
    from hwm_agents.experts.train import ExpertRecipe, check_resumable, recipe_path

    saved = load_config(ExpertRecipe, recipe_path("stand"), ["hidden=[8]", "envs=1"])
    run = tmp_path / "run"
    save_checkpoint(run / "train_state", {"x": torch.zeros(1)}, {"recipe": to_dict(saved)})
    monkeypatch.setattr(  # nothing may train: the refusal comes first
        "stable_baselines3.PPO.__init__", lambda *a, **k: pytest.fail("PPO was built")
    )
    resume = ["train-expert", "stand", "--no-publish", "--run-dir", str(run), "--resume"]
    assert main([*resume, "--set", "envs=1", "--set", "hidden=[16]"]) == 2
    err = _one_line_error(capsys)
    assert "trained with hidden [8] (this recipe: [16])" in err and "--run-dir" in err
    # the budget, the starts and the PPO settings may change on resume; the network may not
    check_resumable(
        run, to_dict(saved), dataclasses.replace(saved, steps=10, start_fraction=0.5, envs=4)
    )
    with pytest.raises(ConfigError, match=r"env_id 'HWM-Stand-v0'.*action_scale 0\.3"):
        check_resumable(
            run,
            to_dict(saved),
            dataclasses.replace(saved, env_id="HWM-Walk-v0", action_scale=0.5),
        )


# --- another agent's checkpoint ----------------------------------------------------------
def test_loading_another_agents_checkpoint_names_its_kind(tmp_path):
    from hwm_agents.sb3 import SB3PPO
    from hwm_agents.tdmpc2 import TDMPC2

    env = gym.make("Pendulum-v1")
    path = SB3PPO(env, device="cpu", threads=1, net_arch=(8,), n_steps=64, batch_size=32).save(
        tmp_path / "ppo"
    )
    with pytest.raises(ValueError, match=r"is a 'sb3-ppo' checkpoint, not 'tdmpc2'"):
        TDMPC2.load(path, env)


@pytest.mark.parametrize("kind", ["tdmpc2", "dreamerv3"])
def test_a_checkpoint_whose_config_was_edited_names_the_file(tmp_path, kind):
    from hwm_agents.common.checkpoint import read_meta
    from hwm_agents.registry import agent_class

    env, cls = gym.make("Pendulum-v1"), agent_class(kind)
    small = {"tdmpc2": {"model_size": "1M", "mlp_dim": 32}, "dreamerv3": {"preset": "small"}}
    path = cls(env, device="cpu", **small[kind]).save(tmp_path / "agent")
    record = read_meta(path)
    config = record["meta"]["config"]
    config[{"tdmpc2": "mlp_dim", "dreamerv3": "units"}[kind]] = 48  # shapes no longer fit
    path.write_text(json.dumps(record))
    with pytest.raises(CheckpointError, match=r"agent\.json does not fit its own config"):
        cls.load(path, env)


# --- malformed checkpoint metadata and expert manifest -----------------------------------
@pytest.mark.parametrize(
    ("field", "value"),
    [("sha256", 123), ("sha256", "abc"), ("tensors", ["x"]), ("tensors", "../x"), ("meta", [])],
)
def test_a_malformed_checkpoint_record_names_the_file_and_field(tmp_path, field, value):
    json_path = save_checkpoint(tmp_path / "c", {"w": torch.zeros(2)}, {"num_timesteps": 3})
    record = json.loads(json_path.read_text())
    json_path.write_text(json.dumps({**record, field: value}))
    with pytest.raises(CheckpointError, match=rf"{re.escape(str(json_path))}: '{field}' must be"):
        load_checkpoint(tmp_path / "c")


@pytest.mark.parametrize("steps", ["abc", -1, 2.5, True])
def test_a_malformed_step_counter_names_the_file(tmp_path, steps):
    json_path = save_checkpoint(tmp_path / "c", {"w": torch.zeros(2)}, {"num_timesteps": steps})
    with pytest.raises(
        CheckpointError, match=rf"{re.escape(str(json_path))}: 'num_timesteps' must be"
    ):
        load_checkpoint(tmp_path / "c")
    assert load_checkpoint(save_checkpoint(tmp_path / "d", {"w": torch.zeros(2)}, {}))[1] == {}


@pytest.mark.parametrize(
    ("text", "shown"),
    [
        ('{"sha256": {', "not valid JSON"),
        ("[1]", "not list"),
        ('{"sha256": {"walk/card.json": 1}}', "walk/card.json is 1"),
    ],
)
def test_a_corrupt_library_manifest_names_the_manifest(tmp_path, text, shown):
    from hwm_agents.experts.library import library_cards, write_manifest

    for name in ("stand", "walk"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "card.json").write_text("{}")
    manifest = tmp_path / "manifest.json"
    manifest.write_text(text)
    for read in (lambda: library_cards(tmp_path), lambda: write_manifest(tmp_path, ["stand"])):
        with pytest.raises(
            CheckpointError, match=rf"{re.escape(str(manifest))}.*{re.escape(shown)}"
        ):
            read()
    assert manifest.read_text() == text  # nothing rewritten


# --- the probes on a missing or foreign checkpoint ---------------------------------------
@pytest.mark.parametrize("tool", ["gate_prior_probe", "mppi_reference_probe"])
def test_probes_refuse_a_missing_checkpoint_as_a_usage_error(tmp_path, capsys, load_tool, tool):
    probe = load_tool(tool)
    missing = tmp_path / "no" / "job"
    with pytest.raises(SystemExit) as exit_info:
        probe.main([str(missing)])
    assert exit_info.value.code == 2
    assert f"no checkpoint at {missing / 'checkpoint.json'}" in capsys.readouterr().err


def test_a_probe_names_the_kind_of_a_foreign_checkpoint(tmp_path, capsys, load_tool):
    job = tmp_path / "job"
    json_path = save_checkpoint(
        job / "checkpoint", {"w": torch.zeros(1)}, {"kind": "sb3-ppo", "obs_dim": 1}
    )
    with pytest.raises(SystemExit):
        load_tool("gate_prior_probe").main([str(job)])
    assert f"{Path(json_path).with_suffix('')} is a 'sb3-ppo' checkpoint, not 'metaworld'" in (
        capsys.readouterr().err
    )


# --- a checkpoint loaded for another env of the same dimensions ------------------------------
@pytest.mark.parametrize("kind", ["tdmpc2", "ppo"])
def test_loading_for_another_env_id_of_the_same_dims_warns(tmp_path, kind):
    import warnings

    import hwm_envs  # noqa: F401
    from hwm_agents.common.agent import OtherEnvWarning
    from hwm_agents.registry import agent_class

    cls = agent_class(kind)
    small = {"tdmpc2": {"model_size": "1M", "mlp_dim": 32}, "ppo": {"net_arch": (8,)}}
    path = cls(gym.make("HWM-Walk-v0"), device="cpu", **small[kind]).save(tmp_path / "agent")
    with pytest.warns(OtherEnvWarning, match="trained on HWM-Walk-v0; loading it for HWM-Stand"):
        cls.load(path, gym.make("HWM-Stand-v0"))
    with warnings.catch_warnings():
        warnings.simplefilter("error", OtherEnvWarning)
        cls.load(path, gym.make("HWM-Walk-v0"))
