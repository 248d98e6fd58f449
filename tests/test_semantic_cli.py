"""`hwm-zoo plan`: prints weights and the plan; bad input exits with a clear message."""

from __future__ import annotations

import json
import socket

import pytest

from hwm_agents.semantic import Plan
from hwm_zoo.cli import main


def test_plan_prints_weights_and_steps(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "open the door and walk through it", "--task", "door"]) == 0
    out = capsys.readouterr().out
    assert "backend: embedding" in out
    assert "weights: press=" in out
    assert "1. walk   until near_handle" in out
    assert "2. press  until door_ajar" in out
    assert "until passed_door" in out


def test_plan_json_is_a_valid_plan(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "Touch the goal with your left hand.", "--task", "reach", "--json"]) == 0
    plan = Plan.from_json(capsys.readouterr().out)
    assert plan.experts == ("reach",) and plan.steps[0].binding == {"goal_rel": "goal"}


def test_plan_evaluate_acts_the_plan_out_with_the_experts(
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = ["plan", "stand still", "--task", "stand", "--backend", "uniform", "--evaluate", "1"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert (
        "1. " in out and "plan alone on HWM-Stand-v0 (linear fusion, 1 episode from seed 0)" in out
    )
    assert main([*args, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["episodes"] == 1 and 0 < result["length_mean"] <= 1000
    assert Plan.from_dict(result["plan"]).backend == "uniform"
    with pytest.raises(SystemExit):
        main(["plan", "stand still", "--evaluate", "1"])  # --task all has no env
    assert "needs N >= 1 and one --task" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*args, "--seed", "-1"])  # refused before the episodes, not by gymnasium
    assert "--seed must be >= 0, got -1" in capsys.readouterr().err


def test_http_backend_falls_back_when_the_server_is_down(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with socket.socket() as s:  # a free port with nothing listening
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    argv = [
        "plan",
        "Run forward.",
        "--backend",
        "http",
        "--base-url",
        f"http://127.0.0.1:{port}/v1",
        "--model",
        "m",
        "--max-retries",
        "0",
        "--json",
    ]
    assert main(argv) == 0
    captured = capsys.readouterr()
    plan = json.loads(captured.out)
    assert plan["backend"] == "embedding" and plan["metadata"]["fallback"]["from"] == "http"
    assert "warning: HTTPChatPlanner" in captured.err


def test_bad_input_exits_with_a_message(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "   "]) == 2
    assert "instruction is empty" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["plan", "walk", "--backend", "http"])
    assert exit_info.value.code == 2
    assert "--base-url and --model" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["plan", "walk", "--backend", "gpt"])
    assert "invalid choice: 'gpt'" in capsys.readouterr().err


def test_no_command_prints_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 0
    assert "plan" in capsys.readouterr().out
