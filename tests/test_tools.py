"""tools/: the reference-run scripts (staging verified checkpoints, starting lanes, forks)."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from hwm_agents.common.checkpoint import save_checkpoint, sha256_file

from helpers import SMALL_TDMPC2, set_args

ROOT = Path(__file__).resolve().parents[1]


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=repo, check=True, capture_output=True, text=True
    ).stdout


def _snapshot(repo: Path, *roots: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, str(ROOT / "tools" / "snapshot_runs.py"), *(roots or ("runs",))],
        cwd=repo,
        env=env,
        capture_output=True,
        text=True,
    )


def test_snapshot_stages_verified_checkpoints_of_unfinished_jobs_only(tmp_path):
    repo = tmp_path / "repo"
    job, done = repo / "runs" / "a" / "seed0", repo / "runs" / "b" / "seed0"
    for folder, finished in ((job, False), (done, True)):
        folder.mkdir(parents=True)
        save_checkpoint(folder / "checkpoint", {"w": torch.arange(4.0)}, {"num_timesteps": 7})
        (folder / "eval.csv").write_text("step,return_mean\n0,1.0\n")
        (folder / "result.json").write_text(json.dumps({"finished": finished}))
    (repo / ".gitignore").write_text("runs/**/checkpoint.*\n")
    _git(repo, "init", "-q")
    for wrong in ("--help-me", "runz"):  # a mistyped flag or folder stages nothing
        refused = _snapshot(repo, wrong)
        assert refused.returncode == 2 and not _git(repo, "diff", "--cached", "--name-only")
    result = _snapshot(repo)
    assert result.returncode == 0, result.stderr
    assert "checkpoint at step 7 staged" in result.stdout and "finished" in result.stdout
    staged = set(_git(repo, "diff", "--cached", "--name-only").split())
    assert staged == {
        f"runs/a/seed0/{name}"
        for name in ("checkpoint.json", "checkpoint.safetensors", "eval.csv", "result.json")
    }
    blob = _git(repo, "ls-files", "-s", "runs/a/seed0/checkpoint.safetensors").split()[1]
    assert blob == _git(repo, "hash-object", str(job / "checkpoint.safetensors")).strip()
    assert json.loads(_git(repo, "show", ":runs/a/seed0/checkpoint.json"))["sha256"] == sha256_file(
        job / "checkpoint.safetensors"
    )


def test_snapshot_refuses_a_checkpoint_that_does_not_match_its_record(
    tmp_path, monkeypatch, load_tool
):
    snapshot_runs = load_tool("snapshot_runs")
    monkeypatch.setattr(snapshot_runs, "RETRIES", 2)
    monkeypatch.setattr(snapshot_runs.time, "sleep", lambda _: None)
    folder = tmp_path / "job"
    folder.mkdir()
    save_checkpoint(folder / "checkpoint", {"w": torch.zeros(3)}, {"num_timesteps": 1})
    (folder / "checkpoint.safetensors").write_bytes(b"tampered")
    with pytest.raises(RuntimeError, match="kept changing"):
        snapshot_runs.verified_copy(folder, tmp_path)


def test_reference_runs_script_refuses_an_unknown_lane(tmp_path):
    env = {**os.environ, "HWM_ZOO": "echo", "HWM_LANES": str(tmp_path)}
    result = subprocess.run(
        ["bash", str(ROOT / "tools" / "reference_runs.sh"), "door", "nope"],
        env=env,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2 and "unknown lane 'nope'" in result.stderr
    assert not list(tmp_path.iterdir())  # nothing was started


def test_reference_runs_script_runs_each_lane_in_its_order_of_priority(tmp_path):
    env = {**os.environ, "HWM_ZOO": "echo", "HWM_LANES": str(tmp_path)}
    script = ROOT / "tools" / "reference_runs.sh"
    subprocess.run(["bash", str(script)], env=env, check=True, capture_output=True)
    logs = {lane: tmp_path / f"{lane}.log" for lane in ("door", "cpu")}
    deadline = time.monotonic() + 30
    lines: dict[str, list[str]] = {}
    while time.monotonic() < deadline:  # the lanes run in the background
        lines = {k: f.read_text().splitlines() if f.is_file() else [] for k, f in logs.items()}
        if len(lines["door"]) == 5 and len(lines["cpu"]) == 2:
            break
        time.sleep(0.1)
    board = "leaderboard --preset {0} --out zoo/results/reference/{0} --workers 1 --no-progress"
    door = board.format("door")
    assert lines["door"] == [
        door + " --agents tdmpc2",
        door + " --seeds 0 --agents metaworld_trust_region_no_gate metaworld_trust_region_uniform"
        " metaworld_trust_region_no_guidance",
        door + " --seeds 0 --agents metaworld dreamerv3",
        door + " --seeds 0",
        door,  # everything else last
    ]
    assert lines["cpu"] == [
        board.format("cpu") + " --agents metaworld_trust_region metaworld",
        board.format("cpu"),
    ]


def test_submission_size_counts_a_replaced_binary_twice_and_fails_over_the_margin(
    tmp_path, monkeypatch, capsys, load_tool
):
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q", "-b", "main")
    _git(repo, "config", "user.email", "t@t")
    _git(repo, "config", "user.name", "t")
    (repo / "README").write_text("base\n")
    _git(repo, "add", ".")
    _git(repo, "commit", "-qm", "base")
    base = _git(repo, "rev-parse", "HEAD").strip()
    rng = np.random.default_rng(0)
    blob = repo / "checkpoint.safetensors"
    for _ in range(2):  # added, then replaced: forward 1 MiB + (reverse 1 MiB + forward 1 MiB)
        blob.write_bytes(rng.bytes(1 << 20))
        _git(repo, "add", "-f", blob.name)
        _git(repo, "commit", "-qm", "checkpoint")
    (repo / "notes.txt").write_text("staged\n")
    _git(repo, "add", "notes.txt")
    tool = load_tool("submission_size")
    monkeypatch.chdir(repo)
    assert tool.session_base() == base  # the reflog's oldest entry of main
    assert tool.main([]) == 0
    out = capsys.readouterr().out
    assert "staged" in out
    text = tool.diff_bytes(f"{base}..HEAD")
    commits = sum(
        tool.diff_bytes(f"{c}^!") for c in _git(repo, "rev-list", f"{base}..HEAD").split()
    )
    # base85 of deflated random bytes: ~1.25 bytes of text per byte; three MiB in all
    assert 3.4 * tool.MIB < commits < 4.4 * tool.MIB
    assert commits > 1.6 * text  # the range diff alone would hide the replaced bytes
    monkeypatch.setattr(tool, "DIFF_LIMIT", 4 * tool.MIB)
    assert tool.main([base, "--margin", "0.8"]) == 1
    assert "OVER 80% of a limit" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        tool.main(["not-a-commit"])


def test_door_probe_holds_the_latch_open_only_when_asked_and_validates_its_inputs(
    capsys, load_tool
):
    import gymnasium as gym

    import hwm_envs  # noqa: F401

    probe = load_tool("door_probe")
    env = gym.make("HWM-Door-v0")
    hinge = env.unwrapped.task._door_v

    class Push:  # the keyframe's targets, and a steady 80 N·m on the door hinge
        def act(self, parts):
            env.unwrapped.data.qfrc_applied[hinge] = 80.0
            return np.zeros(19, dtype=np.float32)

    unlatched = probe.episode(env, Push(), 0, 60, None, unlatched=True)
    latched = probe.episode(env, Push(), 0, 60, None, unlatched=False)  # restored after that
    assert latched["max_door_angle"] < 0.05 and unlatched["max_door_angle"] > 0.3
    assert latched["length"] == 60 and set(latched["steps_held"]) >= {"door_open", "upright"}
    assert "switched_at" not in latched

    class Still:  # hands the door back to its spring
        def act(self, parts):
            env.unwrapped.data.qfrc_applied[hinge] = 0.0
            return np.zeros(19, dtype=np.float32)

    handed = probe.episode(env, Push(), 0, 60, None, unlatched=True, then=Still(), when="door_open")
    assert 0 < handed["switched_at"] < 60 and handed["steps_held"]["door_open"] < 60
    assert (
        probe.main(
            [
                "--expert",
                "reach",
                "--goal-offset",
                "0.1,0,0",
                "--steps",
                "3",
                "--episodes",
                "1",
                "--json",
            ]
        )
        == 0
    )
    report = json.loads(capsys.readouterr().out)
    assert report["goal_offset"] == pytest.approx([0.1, 0, 0]) and report["mean"]["length"] == 3
    for bad in (
        ["--policy", "no/such/checkpoint"],
        ["--expert", "walk", "--policy", "x"],
        ["--expert", "walk", "--goal-offset", "0,0,0"],
        ["--expert", "reach", "--goal-offset", "0,nan,0"],
        ["--expert", "walk", "--episodes", "0"],
    ):
        with pytest.raises(SystemExit):
            probe.main(bad)


def test_episode_phases_finds_where_each_episode_fell(tmp_path, capsys, load_tool):
    tool = load_tool("episode_phases")
    (tmp_path / "result.json").write_text(json.dumps({"env_id": "HWM-Door-v0"}))
    (tmp_path / "train.csv").write_text(  # episode 1 falls at its 30th step, episode 2 runs out
        "step,episode,return,length\n30,1,12.5,30\n1030,2,840.0,1000\n"
    )
    header = "step,plan_step,w_press,w_walk,w_tilde_press,w_tilde_walk\n"
    walk, press = "0.1,0.9,0.9,0.1", "0.9,0.1,0.1,0.9"  # w̃ disagrees with w: w names the step
    rows = [f"0,0,{walk}", f"10,0,{walk}", f"20,1,{press}"]  # episode 1: walk, then press
    rows += [f"30,3,{press}", f"30,0,{walk}", f"500,1,{press}"]  # step 30 twice: the later counts
    (tmp_path / "steps.csv").write_text(header + "\n".join(rows) + "\n")
    first, second = tool.read_episodes(tmp_path)
    assert first.fell and first.phases == ((0, "walk", 0), (1, "press", 20))
    assert not second.fell and second.phases == ((0, "walk", 0), (1, "press", 470))
    tool.main([str(tmp_path), "--from-step", "0"])
    report = capsys.readouterr().out
    assert "2 episode(s): 1 fell, 1 ran to the limit." in report
    assert "Falls by the plan step they happened in: 1:press: 1." in report
    assert "Falls per 5k env steps: 0–5k: 1 of 2." in report
    assert tool.falls_by_window([first, second], 1000) == [(0, 1, 1), (1000, 0, 1)]
    tool.main([str(tmp_path), "--from-step", "30"])
    assert "1 episode(s): 0 fell" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        tool.main([str(tmp_path / "missing")])
    with pytest.raises(SystemExit):
        tool.main([str(tmp_path), "--window", "0"])


TINY_SETTINGS = {**SMALL_TDMPC2, "batch_size": 16, "seed_steps": 50}  # a Pendulum job in seconds
TINY_JOB = [
    *set_args(TINY_SETTINGS),
    *("--eval-every", "100", "--eval-episodes", "1", "--checkpoint-every", "100"),
]


def _eval_steps(job: Path) -> list[int]:
    with open(job / "eval.csv", newline="") as f:
        return [int(row["step"]) for row in csv.DictReader(f)]


def test_fork_continues_a_job_from_an_earlier_checkpoint_under_changed_settings(
    tmp_path, capsys, load_tool
):
    from hwm_zoo.cli import main as zoo

    tool = load_tool("fork_run")
    source, target, early = tmp_path / "job", tmp_path / "fork", tmp_path / "early"
    train = ["train", "tdmpc2", "Pendulum-v1", *TINY_JOB]
    assert zoo([*train, "--out", str(source), "--steps", "100"]) == 0
    early.mkdir()
    for path in source.glob("checkpoint.*"):
        shutil.copy(path, early / path.name)
    assert zoo([*train, "--out", str(source), "--steps", "200"]) == 0
    with pytest.raises(ValueError, match="forkable"):
        tool.fork(source, target, {"lr": 1e-4})  # the optimizers keep the checkpoint's
    with pytest.raises(ValueError, match="nothing to change"):
        tool.fork(source, target, {})
    (tmp_path / "a_file").write_text("")
    with pytest.raises(NotADirectoryError):
        tool.fork(source, tmp_path / "a_file", {"plan_pessimism": 1.0})
    anonymous = tmp_path / "anonymous"  # a record without its agent
    shutil.copytree(source, anonymous)
    record = json.loads((anonymous / "result.json").read_text())
    del record["agent"]
    (anonymous / "result.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"lacks \['agent'\]"):
        tool.fork(anonymous, target, {"plan_pessimism": 1.0})
    assert not target.exists()  # refused before writing anything

    info = tool.fork(source, target, {"plan_pessimism": 1.0}, early / "checkpoint")
    assert info["step"] == 100 and info["changes"] == {"plan_pessimism": 1.0}
    assert info["source_sha256"] == json.loads((early / "checkpoint.json").read_text())["sha256"]
    assert json.loads((target / "fork.json").read_text()) == info
    assert _eval_steps(target) == [0, 100] and _eval_steps(source) == [0, 100, 200]
    record = json.loads((target / "result.json").read_text())
    assert record["config"]["plan_pessimism"] == 1.0 and not record["finished"]
    assert [(s["from_step"], s["to_step"]) for s in record["segments"]] == [(0, 100)]
    with pytest.raises(FileExistsError):
        tool.fork(source, target, {"plan_pessimism": 2.0})

    assert record["overrides"] == {**TINY_SETTINGS, "plan_pessimism": 1.0}
    assert zoo([*train, "--out", str(target), "--steps", "200"]) == 2  # the source's job
    assert "'plan_pessimism': 1.0" in capsys.readouterr().err
    changed = [*train, "--set", "plan_pessimism=1.0"]
    assert zoo([*changed, "--out", str(target), "--steps", "200"]) == 0  # resumes as any job
    assert "resumed at step 100" in capsys.readouterr().out
    assert _eval_steps(target) == [0, 100, 200]
    resumed = json.loads((target / "result.json").read_text())
    assert resumed["config"]["plan_pessimism"] == 1.0 and resumed["finished"]

    other = tmp_path / "other"  # a checkpoint of another job is refused
    assert zoo([*train, "--out", str(other), "--steps", "100", "--set", "mlp_dim=48"]) == 0
    with pytest.raises(ValueError, match="not written by the job"):
        tool.fork(source, tmp_path / "fork2", {"plan_pessimism": 1.0}, other / "checkpoint")
    with pytest.raises(SystemExit):
        tool.main([str(source), str(tmp_path / "fork3"), "--set", "num_q=3"])
    assert "forkable" in capsys.readouterr().err


def test_constraints_pin_every_requirement_within_its_declared_range(load_tool):
    """constraints.txt (what `make setup` installs) must cover pyproject.toml: a requirement
    missing from it, or pinned outside its range, would float or fail to install in CI."""
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    tool = load_tool("install_requirements")
    pins = {}
    for line in tool.CONSTRAINTS.read_text().splitlines():
        if line and not line.startswith("#"):
            name, _, version = line.partition("==")
            assert version and "+" not in version, f"not a plain pin: {line!r}"
            pins[canonicalize_name(name)] = version
    normal, no_deps = tool.requirements({"dev", "ray"})
    for spec in normal + no_deps:
        requirement = Requirement(spec)
        name = canonicalize_name(requirement.name)
        assert name in pins, f"{requirement.name} is not pinned in constraints.txt"
        assert requirement.specifier.contains(pins[name], prereleases=True), (
            f"constraints.txt pins {requirement.name}=={pins[name]}, outside {spec!r}"
        )


def test_frozen_constraints_drop_hwm_editables_and_local_labels(load_tool):
    tool = load_tool("install_requirements")
    freeze = "-e git+https://x/hwm#egg=hwm\nhwm==0.1.0\ntorch==2.13.0+cpu\nZeta==1\nalpha==2\n"
    pins = [line for line in tool.frozen_constraints(freeze).splitlines() if "==" in line]
    assert pins == ["alpha==2", "torch==2.13.0", "Zeta==1"]
    with pytest.raises(ValueError, match="no pinned packages"):
        tool.frozen_constraints("-e /src/hwm\n")


def test_install_requirements_runs_pip_under_the_constraints_unless_latest():
    script = [sys.executable, str(ROOT / "tools" / "install_requirements.py"), "--dry-run"]
    pinned = subprocess.run(script, check=True, capture_output=True, text=True).stdout
    latest = subprocess.run([*script, "--latest"], check=True, capture_output=True, text=True)
    commands = pinned.splitlines()
    assert commands and all(f"-c {ROOT / 'constraints.txt'}" in c for c in commands)
    assert "constraints.txt" not in latest.stdout
