"""End-to-end tests of the hwm-zoo jobs: train (resume, skip), train-expert, experts."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from hwm_agents.experts import library_root
from hwm_zoo.cli import main

from helpers import SMALL_TDMPC2, set_args

TINY_TDMPC2 = set_args({**SMALL_TDMPC2, "batch_size": 32, "seed_steps": 100, "pretrain_updates": 5})


def _contents(folder):
    """Every file under `folder` (but run locks) by relative path: to check nothing changed."""
    return {
        p.relative_to(folder): p.read_bytes()
        for p in folder.rglob("*")
        if p.is_file() and p.suffix != ".lock"
    }


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_train_job_evaluates_checkpoints_resumes_and_skips(tmp_path, capsys):
    out = tmp_path / "job"
    args = [
        "train",
        "tdmpc2",
        "Pendulum-v1",
        "--out",
        str(out),
        "--eval-every",
        "100",
        "--eval-episodes",
        "1",
        "--final-eval-episodes",
        "2",
        "--checkpoint-every",
        "100",
        *TINY_TDMPC2,
    ]
    assert main([*args, "--steps", "200"]) == 0
    assert [int(r["step"]) for r in _rows(out / "eval.csv")] == [0, 100, 200]
    # only the last evaluation, the one the table reports, runs the final episode count
    assert [int(r["episodes"]) for r in _rows(out / "eval.csv")] == [1, 1, 2]
    record = json.loads((out / "result.json").read_text())
    assert record["finished"] and record["num_timesteps"] == 200
    assert record["config"]["mlp_dim"] == 64 and "hardware" in record and "commit" in record
    assert (out / "curve.png").stat().st_size > 1000
    assert main([*args, "--steps", "200"]) == 0
    assert "finished already" in capsys.readouterr().out
    bare = args[: -len(TINY_TDMPC2)]  # without --set, the folder's run keeps its settings
    assert main([*bare, "--steps", "300"]) == 0  # a larger budget resumes from the checkpoint
    assert "resumed at step 200" in capsys.readouterr().out
    assert json.loads((out / "result.json").read_text())["overrides"]["mlp_dim"] == 64
    assert [int(r["step"]) for r in _rows(out / "eval.csv")] == [0, 100, 200, 300]
    segments = json.loads((out / "result.json").read_text())["segments"]
    assert [(s["from_step"], s["to_step"]) for s in segments] == [(0, 200), (200, 300)]
    assert all(s["commit"] and s["cpu"] and s["wall_s"] >= 0 for s in segments)
    # a resumed run starts a fresh episode: Pendulum's 200-step episode is still open at 300
    assert [int(r["step"]) for r in _rows(out / "train.csv")] == [200]
    # another job in the same folder, or a budget below the checkpoint, is refused untouched
    files = _contents(out)
    for extra, message in [
        (["--steps", "300", "--seed", "3"], "seed 3"),
        (["--steps", "300", "--set", "mlp_dim=48"], "'mlp_dim': 48"),
        (["--steps", "200"], "past the 200 steps"),
    ]:
        assert main([*args, *extra]) == 2
        assert message in capsys.readouterr().err and _contents(out) == files
    other_env = ["train", "tdmpc2", "MountainCarContinuous-v0", *args[3:], "--steps", "300"]
    assert main(other_env) == 2
    assert "holds a run of tdmpc2 on Pendulum-v1" in capsys.readouterr().err
    assert _contents(out) == files
    for path in out.glob("checkpoint.*"):  # a lost checkpoint: refused, the run's logs kept
        path.unlink()
    files = _contents(out)
    assert main([*args, "--steps", "400"]) == 2
    assert "recorded to step 300, but its checkpoint is gone" in capsys.readouterr().err
    assert _contents(out) == files


def test_train_records_the_final_agents_episode_with_video(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    out = tmp_path / "job"
    args = ["train", "tdmpc2", "HWM-Stand-v0", "--out", str(out), "--steps", "60", *TINY_TDMPC2]
    args += ["--eval-every", "60", "--eval-episodes", "1", "--video"]
    assert main(args) == 0
    video = out / "eval.mp4"
    assert f"video: {video}" in capsys.readouterr().out and video.stat().st_size > 1000
    stamp = video.stat().st_mtime_ns
    assert main(args) == 0  # finished: skipped, and the video is kept as it is
    assert video.stat().st_mtime_ns == stamp


def test_a_finished_job_asked_for_more_final_episodes_is_evaluated_again(tmp_path, capsys):
    out = tmp_path / "job"
    args = ["train", "tdmpc2", "Pendulum-v1", "--out", str(out), "--steps", "100"]
    args += ["--eval-every", "100", "--eval-episodes", "1", "--checkpoint-every", "100"]
    assert main([*args, *TINY_TDMPC2]) == 0
    before = _rows(out / "eval.csv")
    assert main([*args, *TINY_TDMPC2, "--final-eval-episodes", "2"]) == 0
    assert "ran again over 2 episodes" in capsys.readouterr().out
    after = _rows(out / "eval.csv")
    assert [(r["step"], r["episodes"]) for r in after] == [("0", "1"), ("100", "2")]
    assert after[0] == before[0] and after[1]["wall_s"] == before[1]["wall_s"]
    record = json.loads((out / "result.json").read_text())
    assert record["final_evaluation"]["replaced"] == before[1]
    assert record["finished"] and record["final_evaluation"]["episodes"] == 2
    assert main([*args, *TINY_TDMPC2, "--final-eval-episodes", "2"]) == 0  # now it is done
    assert "finished already" in capsys.readouterr().out
    for path in out.glob("checkpoint.*"):
        path.unlink()
    assert main([*args, *TINY_TDMPC2, "--final-eval-episodes", "3"]) == 2
    assert "its checkpoint is gone" in capsys.readouterr().err
    assert _rows(out / "eval.csv") == after  # nothing lost


def test_a_finished_sac_job_drops_its_replay_buffer_and_can_still_be_extended(tmp_path, capsys):
    out = tmp_path / "sac"
    args = ["train", "sac", "Pendulum-v1", "--out", str(out), "--eval-episodes", "1"]
    small = ["--set", "net_arch=[32,32]", "--set", "batch_size=32", "--set", "learning_starts=50"]
    args += [*small, "--eval-every", "100", "--checkpoint-every", "100"]
    assert main([*args, "--steps", "200"]) == 0
    meta = json.loads((out / "checkpoint.json").read_text())["meta"]
    assert meta["buffer"] is None and meta["num_timesteps"] == 200
    assert main([*args, "--steps", "300"]) == 0  # refills 50 transitions, then updates again
    assert "resumed at step 200" in capsys.readouterr().out
    assert [int(r["step"]) for r in _rows(out / "eval.csv")] == [0, 100, 200, 300]
    assert json.loads((out / "result.json").read_text())["finished"]


def test_sb3_on_an_hwm_env_starts_from_the_humanoidbench_settings(tmp_path):
    """`hwm-zoo train ppo HWM-...` runs the YAML's task settings (as the leaderboard does),
    with --set on top; on another env it keeps stable-baselines3's defaults."""
    out = tmp_path / "ppo"
    tiny = ["--set", "n_steps=32", "--set", "batch_size=32", "--set", "net_arch=[16]"]
    args = ["train", "ppo", "HWM-Stand-v0", "--out", str(out), "--steps", "64", *tiny]
    assert main([*args, "--eval-every", "64", "--eval-episodes", "1"]) == 0
    record = json.loads((out / "result.json").read_text())
    assert record["overrides"] == {
        "n_envs": 4,
        "learning_rate": 3e-5,
        "batch_size": 32,
        "n_steps": 32,
        "net_arch": [16],
    }
    assert record["config"]["n_envs"] == 4 and record["config"]["learning_rate"] == 3e-5
    other = tmp_path / "pendulum"
    args = ["train", "ppo", "Pendulum-v1", "--out", str(other), "--steps", "32", *tiny]
    assert main([*args, "--eval-every", "32", "--eval-episodes", "1"]) == 0
    config = json.loads((other / "result.json").read_text())["config"]
    assert config["n_envs"] == 1 and config["learning_rate"] == 3e-4


def test_resumed_segments_are_cut_at_the_checkpoint():
    from hwm_zoo.train import earlier_segments

    record = {
        "segments": [
            {"from_step": 0, "to_step": 5000, "commit": "a", "cpu": "x"},
            {"from_step": 5000, "to_step": 7300, "commit": "b", "cpu": "y"},
        ]
    }
    assert [(s["from_step"], s["to_step"]) for s in earlier_segments(record, 7000)] == [
        (0, 5000),
        (5000, 7000),
    ]
    assert [s["commit"] for s in earlier_segments(record, 5000)] == ["a"]
    legacy = earlier_segments(
        {"num_timesteps": 2600, "commit": "c", "wall_s": 9.0, "hardware": {"cpu": "z"}}, 2500
    )
    assert legacy[0]["to_step"] == 2500 and "last writer" in legacy[0]["note"]
    assert earlier_segments({}, 0) == []


def test_train_job_errors_are_clear(tmp_path, capsys):
    out = str(tmp_path / "x")
    assert main(["train", "tdmpc2", "HWM-Fly-v0", "--steps", "10", "--out", out]) == 2
    assert "HWM-Fly" in capsys.readouterr().err
    assert (
        main(["train", "tdmpc2", "Pendulum-v1", "--steps", "10", "--out", out, "--set", "horizn=3"])
        == 2
    )
    assert "did you mean horizon" in capsys.readouterr().err
    assert not Path(out).exists()  # refused before anything was written: no folder left
    assert main(["train", "tdmpc2", "Pendulum-v1", "--steps", "0", "--out", out]) == 2
    zero = ["--final-eval-episodes", "0"]
    assert main(["train", "tdmpc2", "Pendulum-v1", "--steps", "10", "--out", out, *zero]) == 2
    assert "final_eval_episodes" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["train", "nosuchagent", "Pendulum-v1", "--steps", "10", "--out", out])
    assert "invalid choice: 'nosuchagent'" in capsys.readouterr().err


def test_a_job_folder_in_use_is_refused(tmp_path, capsys):
    from hwm_agents.common.checkpoint import run_lock

    out = tmp_path / "busy"
    with run_lock(out):
        assert main(["train", "tdmpc2", "Pendulum-v1", "--steps", "10", "--out", str(out)]) == 2
        assert "in use by another running job" in capsys.readouterr().err
        assert main(["train-expert", "stand", "--run-dir", str(out), "--steps", "10"]) == 2
    assert not (out / "checkpoint.json").exists()


def test_train_expert_end_to_end(tmp_path, monkeypatch, capsys):
    """A tiny run: checkpoint, curve, resume, publish into a private library copy; no folder
    left in the temp folder (SB3's default logger makes one there per learn() call)."""
    temp = tmp_path / "tmp"
    temp.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(temp))
    root = tmp_path / "experts"
    shutil.copytree(library_root(), root)
    monkeypatch.setattr("hwm_agents.experts.library.library_root", lambda: root)
    monkeypatch.setattr("hwm_agents.experts.train.library_root", lambda: root)
    run = tmp_path / "run"
    common = [
        "train-expert",
        "stand",
        "--run-dir",
        str(run),
        "--set",
        "envs=2",
        "--set",
        "n_steps=256",
        "--set",
        "batch_size=256",
        "--set",
        "epochs=1",
        "--set",
        "chunk_steps=512",
        "--set",
        "eval_episodes=1",
        "--set",
        "hidden=[32, 32]",
    ]
    assert main([*common, "--steps", "512", "--no-publish"]) == 0
    assert len(_rows(run / "curve.csv")) == 1
    assert main([*common, "--steps", "512"]) == 2  # exists: needs --resume
    assert "--resume" in capsys.readouterr().err
    # the shipped stand expert (892 over 5 episodes) is not replaced by a worse or other-judged run
    shipped = _contents(root)
    assert main([*common, "--steps", "1024", "--resume"]) == 0
    assert "stand: not published: " in capsys.readouterr().out
    assert _contents(root) == shipped
    assert not list(temp.glob("SB3-*"))
    assert [int(r["steps"]) for r in _rows(run / "curve.csv")] == [512, 1024]
    from hwm_agents.experts.train import PublishRefusedError, publish_expert

    with pytest.raises(PublishRefusedError, match=r"episodes 5 vs 1"):
        publish_expert("stand", run, root=root)
    judged_alike = json.loads((root / "stand" / "policy.json").read_text())
    judged_alike["meta"]["training_eval"]["episodes"] = 1
    (root / "stand" / "policy.json").write_text(json.dumps(judged_alike))
    with pytest.raises(PublishRefusedError, match=r"below the library's stand \(892\.1\)"):
        publish_expert("stand", run, root=root)
    (root / "stand" / "policy.json").write_bytes(shipped[Path("stand/policy.json")])
    assert main([*common, "--steps", "1024", "--resume", "--force-publish"]) == 0
    assert main([*common, "--force-publish", "--no-publish"]) == 2
    record = json.loads((root / "stand" / "policy.json").read_text())
    assert record["tensors"] == "policy.safetensors"
    assert record["meta"]["hidden"] == [32, 32] and record["meta"]["training"]["steps"] >= 512
    from hwm_agents.common.checkpoint import CheckpointError
    from hwm_agents.experts import load_expert

    assert load_expert("stand", root=root).layers[0][0].shape == (32, 49)
    # a finished run resumed again republishes nothing: the card's recorded evaluation stays
    from hwm_agents.experts.evaluate import record_evaluation

    record_evaluation(
        [{"expert": "stand", "env_id": "HWM-Stand-v0", "return_mean": 1.0}], root=root
    )
    card = (root / "stand" / "policy.json").read_text()
    assert "evaluation" in json.loads(card)["meta"]
    assert main([*common, "--steps", "1024", "--resume"]) == 0
    assert (root / "stand" / "policy.json").read_text() == card
    # publishing one expert checks the others first: a modified file is not re-blessed
    manifest = (root / "manifest.json").read_text()
    walk_card = root / "walk" / "card.json"
    original = walk_card.read_text()
    walk_card.write_text(original.replace("walk", "stroll", 1))
    with pytest.raises(CheckpointError, match=r"walk/card\.json"):
        publish_expert("stand", run, root=root)
    assert (root / "manifest.json").read_text() == manifest
    walk_card.write_text(original)
    # a name the library lacks is refused before training, unless it is not to be published
    config = root / "stand" / "train.yaml"
    assert main(["train-expert", "stand2", "--config", str(config), "--run-dir", str(run)]) == 2
    assert "no expert 'stand2' to publish into" in capsys.readouterr().err
    assert main(["train-expert", "stand", "--set", "nosuch=1", "--run-dir", str(run)]) == 2
    # a changed evaluation: --reset-best makes the next evaluation the best, whatever it scores
    assert main([*common, "--steps", "1536", "--reset-best", "--no-publish"]) == 2
    assert main([*common, "--steps", "1536", "--resume", "--reset-best", "--no-publish"]) == 0
    assert "best evaluation reset" in capsys.readouterr().out
    best = json.loads((run / "best.json").read_text())["meta"]["training"]["steps"]
    assert best == 1536
    # an earlier run's curve and best policy without its train_state: a fresh start is refused
    orphan = tmp_path / "orphan"
    shutil.copytree(run, orphan, ignore=shutil.ignore_patterns("train_state.*"))
    files = _contents(orphan)
    assert main([*common[:2], "--run-dir", str(orphan), *common[4:], "--no-publish"]) == 2
    assert "no train_state to resume" in capsys.readouterr().err
    assert _contents(orphan) == files


def test_experts_command_prints_the_table(tmp_path, capsys):
    assert main(["experts", "stand", "--episodes", "1", "--own-task-only"]) == 0
    out = capsys.readouterr().out
    assert "| stand | HWM-Stand-v0 (own task) |" in out
    assert main(["experts", "fly"]) == 2
    assert main(["experts", "--episodes", "0"]) == 2
    # refused before evaluating: a --json with no folder, a --record that would thin the cards
    assert main(["experts", "stand", "--json", str(tmp_path / "no" / "rows.json")]) == 2
    assert "no folder for --json" in capsys.readouterr().err
    assert main(["experts", "stand", "--record", "--own-task-only"]) == 2
    assert "--record needs every task" in capsys.readouterr().err
