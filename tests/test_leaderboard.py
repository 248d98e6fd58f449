"""The leaderboard: the tiny preset end to end (local and Ray), skip, resume, failures, errors."""

import csv
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hwm_agents.common.config import ConfigError
from hwm_zoo.cli import main
from hwm_zoo.leaderboard import (
    load_preset,
    plan_jobs,
    steps_to_convergence,
    table_preset,
    with_choices,
)
from hwm_zoo.leaderboard.config import LeaderboardError, budget_text, load_entry, steps_text

JOB = Path("tdmpc2") / "stand" / "seed0"  # a job folder of the tiny preset, under its --out


def _leaderboard(out, *args):
    return main(["leaderboard", "--preset", "tiny", "--out", str(out), "--no-progress", *args])


def _eval_rows(folder):
    with open(folder / "eval.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The tiny preset (ppo and tdmpc2 on stand, 300 steps), run once on the local backend."""
    out = tmp_path_factory.mktemp("leaderboard") / "tiny"
    assert _leaderboard(out, "--workers", "2") == 0
    return out


def test_steps_text_keeps_the_half_steps_of_checkpoints():
    # A run stopped at a 2.5k checkpoint is 12.5k, not 12k (Python rounds 12.5 to even).
    cases = {300: "300", 2500: "2.5k", 10000: "10k", 12500: "12.5k", 17500: "17.5k"}
    cases |= {41666.7: "41.7k", 250000: "250k", 1007616: "1M", 1.9e6: "1.9M", 2e6: "2M"}
    assert {n: steps_text(n) for n in cases} == cases


def test_steps_to_convergence_on_constructed_curves():
    steps = [0, 1000, 2000, 3000, 4000, 5000, 6000]
    # 1. the first evaluation from which the return stays at or above the success bar
    assert steps_to_convergence(steps, [5, 100, 810, 800, 820, 830, 840], bar=800) == 2000
    assert steps_to_convergence(steps, [5, 100, 810, 700, 820, 830, 840], bar=800) == 4000
    # above the bar from the start, then falling: not converged (the rule then looks for a
    # plateau, and a curve below its first evaluation has none)
    assert steps_to_convergence(steps[:3], [844, 286, 158], bar=600) is None
    # 2. else the first step from which the 3-point moving average stays within 5% of the bar
    # (40) of its final value: here 366.7 at step 4000, then 400
    plateau = [5, 100, 300, 400, 400, 400, 400]
    assert steps_to_convergence(steps, plateau, bar=800) == 4000
    assert steps_to_convergence(steps, [5, 100, 390, 400, 410, 400, 395], bar=800) == 4000
    # a low curve still doubling is not flat, though it stays within 5% of the bar (30 here):
    # SAC's door seed 0, whose moving average goes 10.6 / 25.3 / 25.1 / 51.5 to 200k
    sac = [3.0, 2.3, 12.6, 12.6, 4.1, 10.1, 9.9, 11.8, 54.3, 9.1, 91.0]
    assert steps_to_convergence([20_000 * k for k in range(11)], sac, bar=600) is None
    # a low curve that has flattened converges: its moving average, 47.3 at 4000, is within
    # 10% of its final 51
    assert steps_to_convergence(steps, [3, 5, 40, 50, 52, 51, 50], bar=600) == 4000
    # still rising: only the last point is near the end, which is not a plateau
    assert steps_to_convergence(steps, [5, 50, 100, 150, 200, 250, 300], bar=800) is None
    # a curve that never rose has not converged, nor has noise near zero (a quick-preset run)
    assert steps_to_convergence(steps, [7, 7, 7, 7, 7, 7, 7], bar=800) is None
    assert steps_to_convergence(steps[:5], [4.5, 4.5, 4.5, 7.6, 3.7], bar=800) is None
    assert steps_to_convergence(steps[:3], [5, 100, 400], bar=800) is None  # too short
    assert steps_to_convergence([], [], bar=800) is None
    with pytest.raises(ValueError):
        steps_to_convergence([0, 1], [1.0], bar=800)


def test_tiny_preset_end_to_end(tiny_run):
    for name in ("leaderboard.md", "leaderboard.csv", "leaderboard.json"):
        assert (tiny_run / name).stat().st_size > 100
    assert (tiny_run / "curves_stand.png").stat().st_size > 5000
    markdown = (tiny_run / "leaderboard.md").read_text()
    assert "| task | metric | ppo | tdmpc2 |" in markdown and "**stand** (bar 800)" in markdown
    assert "tiny preset: 1 seed (0) on stand" in markdown
    table = json.loads((tiny_run / "leaderboard.json").read_text())
    cells = table["tasks"]["stand"]["cells"]
    assert [cells[e]["status"] for e in ("ppo", "tdmpc2")] == ["finished", "finished"]
    for entry, cell in cells.items():  # a seed's return is its last evaluation's
        last = _eval_rows(tiny_run / entry / "stand" / "seed0")[-1]
        assert cell["counted"] and cell["return_mean"] == float(last["return_mean"])
    assert "commit" in table and "hardware" in table
    with open(tiny_run / "leaderboard.csv", newline="") as f:
        assert [(r["entry"], r["status"]) for r in csv.DictReader(f)] == [
            ("ppo", "finished"),
            ("tdmpc2", "finished"),
        ]
    record = json.loads((tiny_run / JOB / "result.json").read_text())
    assert record["finished"] and record["steps"] == 300 and record["seed"] == 0
    assert record["config"]["mlp_dim"] == 64 and record["config"]["threads"] == 1
    assert {"commit", "command", "packages", "hardware", "wall_s"} <= set(record)
    assert (tiny_run / JOB / "checkpoint.safetensors").is_file()
    assert [int(r["step"]) for r in _eval_rows(tiny_run / JOB)] == [0, 150, 300]


def test_first_evaluation_tool_reproduces_a_jobs_step_0_row(tiny_run, capsys, load_tool):
    tool = load_tool("first_evaluation")
    tool.main(["--preset", "tiny", "--entries", "ppo"])
    printed = capsys.readouterr().out
    first = _eval_rows(tiny_run / "ppo" / "stand" / "seed0")[0]
    assert first["step"] == "0" and f"return {float(first['return_mean']):.1f} ±" in printed
    with pytest.raises(SystemExit, match="no job for entry 'sac'"):
        tool.main(["--preset", "tiny", "--entries", "sac"])


def test_rerun_skips_finished_jobs(tiny_run, capsys):
    stamps = {p: p.stat().st_mtime_ns for p in tiny_run.glob("*/stand/seed0/*.*")}
    assert _leaderboard(tiny_run) == 0
    assert "2 finished already (skipped), 0 to run" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # nothing ran, nothing rewritten
    assert _leaderboard(tiny_run, "--table-only") == 0
    assert "| task | metric | ppo | tdmpc2 |" in capsys.readouterr().out


def test_table_only_on_a_folder_without_runs_is_an_error(tmp_path, capsys):
    assert _leaderboard(tmp_path / "typo", "--table-only") == 2
    assert "holds no job of this sweep" in capsys.readouterr().err
    assert not (tmp_path / "typo").exists()


def test_video_is_recorded_for_finished_jobs_and_a_failed_one_fails_no_job(
    tiny_run, tmp_path, capsys
):
    from hwm_zoo.leaderboard.status import format_status, sweep_status

    out = tmp_path / "tiny"
    shutil.copytree(tiny_run, out)
    for path in (out / JOB).glob("checkpoint.*"):  # tdmpc2's video cannot load its agent
        path.unlink()
    assert _leaderboard(out, "--workers", "1", "--video") == 0  # a missing video fails no job
    printed = capsys.readouterr().out
    assert "[tdmpc2/stand/seed0] finished" in printed and "no video (" in printed
    assert (out / "ppo" / "stand" / "seed0" / "eval.mp4").stat().st_size > 1000
    assert "Traceback" in (out / JOB / "video_error.txt").read_text()
    assert not (out / JOB / "error.txt").exists()
    jobs = plan_jobs(with_choices(load_preset("tiny"), video=True), out)
    rows = sweep_status(jobs)
    assert [r["state"] for r in rows] == ["finished", "to record"]
    assert format_status(rows, threads=1).endswith("0 env steps left; 1 video to record.")
    assert [r["state"] for r in sweep_status(plan_jobs(load_preset("tiny"), out))] == [
        "finished",
        "finished",
    ]


def test_ray_backend_runs_the_tiny_preset_with_the_same_results(tiny_run, tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        assert _leaderboard(tmp_path / "ray", "--backend", "ray") == 0
    finally:
        ray.shutdown()
    for job in (JOB, Path("ppo") / "stand" / "seed0"):
        returns = [r["return_mean"] for r in _eval_rows(tmp_path / "ray" / job)]
        assert returns == [r["return_mean"] for r in _eval_rows(tiny_run / job)]
    assert (tmp_path / "ray" / "leaderboard.md").is_file()


def test_a_killed_job_resumes_from_its_checkpoint(tmp_path, capsys):
    out = tmp_path / "killed"
    command = [
        sys.executable,
        "-m",
        "hwm_zoo.cli",
        "leaderboard",
        "--preset",
        "tiny",
        "--agents",
        "tdmpc2",
        "--out",
        str(out),
        "--workers",
        "1",
        "--no-progress",
    ]
    sweep = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )  # its own group: the pool dies with it
    record = out / JOB / "result.json"
    try:
        deadline = time.time() + 120
        while not record.is_file() and sweep.poll() is None and time.time() < deadline:
            time.sleep(0.05)
    finally:
        os.killpg(sweep.pid, signal.SIGKILL)
        sweep.wait()
    killed = json.loads(record.read_text())
    assert not killed["finished"] and killed["num_timesteps"] < 300
    assert _leaderboard(out, "--agents", "tdmpc2") == 0
    printed = capsys.readouterr().out
    assert f"resumed at step {killed['num_timesteps']}" in printed
    # the sweep ran tdmpc2 alone; its table is still the preset's, ppo's column "not run"
    table = json.loads((out / "leaderboard.json").read_text())
    assert table["agents"] == ["ppo", "tdmpc2"]
    assert table["tasks"]["stand"]["cells"]["ppo"]["status"] == "not run"
    assert table["tasks"]["stand"]["cells"]["tdmpc2"]["status"] == "finished"
    steps = [int(r["step"]) for r in _eval_rows(out / JOB)]
    assert steps == [0, 150, 300]
    assert json.loads(record.read_text())["finished"]


def test_plan_alone_column_is_measured_once_and_shown(tmp_path):
    from hwm_zoo.leaderboard.reference import evaluate_plan_references
    from hwm_zoo.leaderboard.table import build_table, format_markdown

    path = tmp_path / "plan.yaml"
    path.write_text("""
agents: [metaworld, tdmpc2]
ours: metaworld
tasks: [stand]
steps: 1000
reference_plan: true
overrides:
  metaworld: {model_size: 1M, planner: uniform, experts: [stand]}
""")
    preset, out, logged = load_preset(str(path)), tmp_path / "out", []
    rows = evaluate_plan_references(preset, out, episodes=1, log=logged.append)
    stand = rows["stand"]
    assert len(logged) == 1 and stand["episodes"] == 1 and stand["return_mean"] > 800
    assert stand["steps"] == "stand" and set(stand["inputs"]["expert_digests"]) == {"stand"}
    assert evaluate_plan_references(preset, out, episodes=1, log=logged.append) == rows
    assert len(logged) == 1  # stored, with what it was computed from
    evaluate_plan_references(preset, out, episodes=2, log=logged.append)
    assert len(logged) == 2  # other inputs: measured again
    table = build_table(preset, plan_jobs(preset, out), rows)
    markdown = format_markdown(table)
    assert "| metaworld plan alone (Σ wᵢπᵢ, no learning) | Imp. (%) |" in markdown
    assert f"| {stand['return_mean']:.1f} ± 0.0 |" in markdown
    without = load_preset("tiny")  # no MetaWorld entry: no column
    assert evaluate_plan_references(without, out, episodes=1) == {}


def test_a_failing_job_is_recorded_and_the_sweep_goes_on(tmp_path, capsys):
    preset = tmp_path / "broken.yaml"
    preset.write_text("""
agents: [ppo, tdmpc2]
tasks: [stand]
steps: 128
eval_every: 128
eval_episodes: 1
overrides:
  ppo: {n_envs: 2, n_steps: 64, batch_size: 64, n_epochs: 1}
  # more elites than samples: a valid config, refused when the agent is built
  tdmpc2: {model_size: 1M, num_samples: 16, num_elites: 32}
""")
    out = tmp_path / "out"
    assert main(["leaderboard", "--preset", str(preset), "--out", str(out), "--no-progress"]) == 1
    assert "[tdmpc2/stand/seed0] failed" in capsys.readouterr().out
    error = (out / JOB / "error.txt").read_text()
    assert error.startswith("Traceback") and "num_elites" in error
    table = json.loads((out / "leaderboard.json").read_text())
    cells = table["tasks"]["stand"]["cells"]
    assert cells["ppo"]["status"] == "finished" and cells["tdmpc2"]["status"] == "failed"
    markdown = (out / "leaderboard.md").read_text()
    assert "| failed |" in markdown and f"\n- {out / JOB}" in markdown


def test_bad_input_is_a_clear_error(tmp_path, capsys, monkeypatch):
    out = tmp_path / "never"

    def error(*args):
        assert main(["leaderboard", "--out", str(out), *args]) == 2
        return capsys.readouterr().err

    message = error("--agents", "dreamer")
    assert "unknown agent 'dreamer'; valid: " in message
    assert all(name in message for name in ("dreamerv3", "ppo", "sac", "tdmpc2"))
    assert "unknown task 'fly'; valid: stand, walk, run, reach, door" in error("--tasks", "fly")
    presets = "cpu, door, paper, quick, tiny"
    assert f"unknown preset 'huge'; valid: {presets}" in error("--preset", "huge")
    assert "unknown backend 'slurm'" in error("--backend", "slurm")
    assert "--address is for --backend ray" in error("--address", "head:6379")
    assert "--steps must be >= 1" in error("--steps", "0")
    bad = tmp_path / "bad.yaml"
    bad.write_text("agents: [ppo]\ntasks: [stand]\nsteps: lots\n")
    assert "key 'steps': default: 'lots' is not a positive integer" in error("--preset", str(bad))
    bad.write_text("agents: [ppo]\ntasks: [stand]\nsteps: 10\noverrides: {ppo: {lr: 1}}\n")
    message = error("--preset", str(bad))
    assert "unknown config key 'lr'" in message and "overrides.ppo" in message
    bad.write_text("agents: [ppo]\ntasks: [stand]\nstep: 10\n")
    assert "unknown config key 'step'" in error("--preset", str(bad))
    # a malformed agent YAML: the file and the key
    agents = tmp_path / "agents"
    agents.mkdir()
    (agents / "ppo.yaml").write_text("default:\n  learning_rat: 1.0e-4\n")
    (agents / "ghost.yaml").write_text("agent: nosuch\n")
    monkeypatch.setattr("hwm_zoo.leaderboard.config.agents_root", lambda: agents)
    bad.write_text("agents: [ppo]\ntasks: [stand]\nsteps: 10\n")
    message = error("--preset", str(bad))
    assert "ppo.yaml [stand]" in message and "did you mean learning_rate" in message
    assert "'nosuch' is not a registered agent" in error("--preset", str(bad), "--agents", "ghost")
    assert not out.exists()


def test_an_entry_extends_another(tmp_path, monkeypatch):
    agents = tmp_path / "agents"
    agents.mkdir()
    monkeypatch.setattr("hwm_zoo.leaderboard.config.agents_root", lambda: agents)
    (agents / "base.yaml").write_text(
        "agent: tdmpc2\ndefault: {lr: 1.0e-3, horizon: 3}\ndoor: {horizon: 5, discount: 0.9}\n"
    )
    (agents / "child.yaml").write_text("extends: base\ndefault: {horizon: 4}\nwalk: {lr: 2.0}\n")
    (agents / "grandchild.yaml").write_text("extends: child\ndoor: {discount: 0.5}\n")
    child = load_entry("child")
    assert child.agent == "tdmpc2" and child.base.name == "base"
    # the base's settings for the task, then this file's default (over the base's door section)
    assert child.settings("door") == {"lr": 1.0e-3, "horizon": 4, "discount": 0.9}
    assert child.settings("walk") == {"lr": 2.0, "horizon": 4}
    assert load_entry("grandchild").settings("door") == {"lr": 1e-3, "horizon": 4, "discount": 0.5}
    assert load_entry("base").settings("door") == {"lr": 1.0e-3, "horizon": 5, "discount": 0.9}

    def message(text):
        (agents / "bad.yaml").write_text(text)
        with pytest.raises(ConfigError) as err:
            load_entry("bad")
        return str(err.value)

    assert "'extends': 'nosuch' is not an entry; valid: bad, base, child, grandchild" in message(
        "extends: nosuch\n"
    )
    (agents / "loop.yaml").write_text("extends: bad\n")
    assert "a cycle: bad -> loop -> bad" in message("extends: loop\n")
    assert "'ppo', but it extends 'base', an entry of 'tdmpc2'" in message(
        "extends: base\nagent: ppo\n"
    )
    assert "unknown sections ['extend']" in message("agent: tdmpc2\nextend: base\n")


def test_the_shipped_variants_extend_the_entries_they_name():
    """Each variant YAML adds its keys to the entry it extends and changes nothing else."""
    changed = {
        ("metaworld_uniform", "metaworld"): {"planner": "uniform"},
        ("metaworld_no_gate", "metaworld"): {"alpha": 1.0},
        ("metaworld_no_guidance", "metaworld"): {"guidance_coef": 0.0},
        ("metaworld_expert_critic", "metaworld_anchored"): {"critic_target": "reference"},
        ("metaworld_trust_region", "metaworld_expert_critic"): {"mpc_ref_radius": 0.1},
        ("metaworld_trust_region_uniform", "metaworld_trust_region"): {"planner": "uniform"},
        ("metaworld_trust_region_no_gate", "metaworld_trust_region"): {"alpha": 1.0},
        ("metaworld_trust_region_no_guidance", "metaworld_trust_region"): {"guidance_coef": 0.0},
    }
    for (name, base), keys in changed.items():
        entry, parent = load_entry(name), load_entry(base)
        assert entry.base.name == base and entry.agent == parent.agent == "metaworld"
        assert entry.settings("door") == {**parent.settings("door"), **keys}, name


def test_an_unreachable_ray_cluster_is_refused_before_anything_is_written(tmp_path, capsys):
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    assert _leaderboard(out, "--backend", "ray", "--address", "127.0.0.1:1") == 2
    assert "cannot reach the Ray cluster at '127.0.0.1:1'" in capsys.readouterr().err
    assert not out.exists()


def test_a_narrowed_sweep_tabulates_the_whole_preset():
    cpu = load_preset("cpu")
    narrowed = with_choices(cpu, agents=["ppo"], tasks=["walk"], seeds=[0], steps=1000)
    shown = table_preset(cpu, narrowed)
    assert (shown.agents, shown.tasks, shown.seeds) == (cpu.agents, cpu.tasks, cpu.seeds)
    assert shown.value("steps", "tdmpc2") == 1000  # another budget is another table
    added = table_preset(cpu, with_choices(cpu, agents=["metaworld_uniform"], seeds=[0, 1]))
    assert added.agents == (*cpu.agents, "metaworld_uniform") and added.seeds == (0, 1)


def test_presets_load_and_expand(tmp_path):
    quick = load_preset("quick")
    assert quick.reference_experts and quick.tasks == ("stand",)
    jobs = plan_jobs(quick, tmp_path)
    assert {j.entry for j in jobs} == {"metaworld", "tdmpc2", "dreamerv3", "sac", "ppo"}
    assert quick.ours_entry == "metaworld"
    tdmpc2 = next(j for j in jobs if j.entry == "tdmpc2")
    assert tdmpc2.overrides["model_size"] == "1M" and tdmpc2.overrides["threads"] == 1
    assert tdmpc2.folder == tmp_path / "tdmpc2" / "stand" / "seed0"
    paper = plan_jobs(load_preset("paper"), tmp_path)
    assert len(paper) == 9 * 4 * 3 and {j.steps for j in paper} == {2_000_000}
    tdmpc2_values = next(j for j in paper if j.entry == "metaworld_tdmpc2_defaults").overrides
    assert tdmpc2_values["lr"] == 3e-4 and tdmpc2_values["discount"] is None
    cpu = plan_jobs(load_preset("cpu"), tmp_path)
    assert len(cpu) == 6 * 2
    trust_region = [j for j in cpu if j.entry == "metaworld_trust_region"]
    assert [j.overrides["planning"] for j in trust_region] == ["cpu"] * 2
    assert {j.final_eval_episodes for j in jobs} == {quick.value("eval_episodes", "ppo")}
    door_preset = load_preset("door")
    door = plan_jobs(door_preset, tmp_path)
    assert len(door) == 14 * 3
    # the table's result over 10 episodes, the curve's points over 3
    assert {(j.eval_episodes, j.final_eval_episodes) for j in door} == {(3, 10)}
    assert "over 3 episodes, the last one over 10;" in budget_text(door_preset)
    assert {j.agent for j in door} == {"metaworld", "tdmpc2", "dreamerv3", "sac", "ppo"}
    assert [j.entry for j in door[:2]] == ["metaworld"] * 2  # the headline agent runs first
    assert {j.entry: j.steps for j in door}["ppo"] == 1_000_000
    no_gate = next(j for j in door if j.entry == "metaworld_no_gate")
    assert no_gate.overrides["alpha"] == 1.0 and no_gate.overrides["model_size"] == "1M"
    anchored = next(j for j in door if j.entry == "metaworld_anchored")
    assert anchored.overrides["mpc_ref_coef"] == 0.3 and anchored.overrides["planning"] == "cpu"
    assert anchored.overrides["mpc_ref_scale"] == "value"
    assert anchored.overrides["gate_prior"] == "plan"
    expert_critic = next(j for j in door if j.entry == "metaworld_expert_critic")
    assert expert_critic.overrides["critic_target"] == "reference"
    assert {k: expert_critic.overrides[k] for k in ("mpc_ref_coef", "gate_prior", "planning")} == {
        "mpc_ref_coef": 0.3,
        "gate_prior": "plan",
        "planning": "cpu",
    }
    assert expert_critic.overrides.get("mpc_ref_radius") is None
    trust = next(j for j in door if j.entry == "metaworld_trust_region")
    assert trust.overrides["mpc_ref_radius"] == 0.1
    assert {k: trust.overrides[k] for k in expert_critic.overrides if k != "mpc_ref_radius"} == {
        k: v for k, v in expert_critic.overrides.items() if k != "mpc_ref_radius"
    }


def _fake_run(job, returns, finished=True, last=(0, 1)):
    """A job folder as run_job leaves it: eval.csv and result.json (no checkpoint needed); `last`
    is the last evaluation's (success rate, episodes), every other one's is (0, 1)."""
    job.folder.mkdir(parents=True)
    steps = [i * job.eval_every for i in range(len(returns))]
    ends = [(0, 1)] * (len(returns) - 1) + [last]
    rows = "".join(
        f"{s},1.0,{r},0,100,{rate},{n}\n"
        for s, r, (rate, n) in zip(steps, returns, ends, strict=True)
    )
    (job.folder / "eval.csv").write_text(
        "step,wall_s,return_mean,return_std,length_mean,success_rate,episodes\n" + rows
    )
    (job.folder / "result.json").write_text(
        json.dumps(
            {
                "agent": job.agent,
                "env_id": job.env_id,
                "steps": job.steps,
                "seed": job.seed,
                "finished": finished,
                "num_timesteps": steps[-1],
                "overrides": job.overrides,
            }
        )
    )


def test_a_finished_job_is_done_only_with_its_final_episodes(tmp_path):
    preset = tmp_path / "mine.yaml"
    preset.write_text(
        "agents: [ppo]\ntasks: [stand]\nsteps: 2000\neval_every: 1000\neval_episodes: 1\n"
    )
    (job,) = plan_jobs(load_preset(str(preset)), tmp_path / "out")
    _fake_run(job, [5, 10, 20])  # its last evaluation ran 1 episode
    assert job.done() and dataclasses.replace(job, final_eval_episodes=1).done()
    assert not dataclasses.replace(job, final_eval_episodes=3).done()


def test_a_folder_holding_another_job_is_refused(tmp_path):
    preset = tmp_path / "mine.yaml"
    preset.write_text("agents: [ppo]\ntasks: [stand]\nsteps: 2000\neval_every: 1000\n")
    (job,) = plan_jobs(load_preset(str(preset)), tmp_path / "out")
    _fake_run(job, [5, 10])
    assert plan_jobs(load_preset(str(preset)), tmp_path / "out") == [job]
    record = json.loads((job.folder / "result.json").read_text())
    for key, value, shown in [
        ("seed", 1, "seed 1"),
        ("env_id", "HWM-Walk-v0", "on HWM-Walk-v0"),
        ("overrides", {**job.overrides, "n_envs": 8}, "'n_envs': 8"),
    ]:
        (job.folder / "result.json").write_text(json.dumps({**record, key: value}))
        with pytest.raises(LeaderboardError, match=shown):
            plan_jobs(load_preset(str(preset)), tmp_path / "out")
    # the runtime keys may differ between the runs of one folder
    changed = {**record, "overrides": {**job.overrides, "threads": 2, "device": "cuda"}}
    (job.folder / "result.json").write_text(json.dumps(changed))
    assert plan_jobs(load_preset(str(preset)), tmp_path / "out") == [job]


def test_table_marks_partial_runs_and_computes_the_improvement(tmp_path):
    from hwm_zoo.leaderboard import build_table
    from hwm_zoo.leaderboard.table import format_markdown

    preset = tmp_path / "mine.yaml"
    preset.write_text(
        "agents: [ppo, sac, tdmpc2]\ntasks: [stand, walk]\nseeds: [0, 1]\n"
        "steps: 5000\neval_every: 1000\neval_episodes: 1\nours: ppo\n"
    )
    preset = load_preset(str(preset))
    jobs = {(j.entry, j.task, j.seed): j for j in plan_jobs(preset, tmp_path / "out")}
    for task in ("stand", "walk"):
        for seed, top in ((0, 440), (1, 460)):  # ppo: 450 ± 10, on its plateau at 2000
            _fake_run(jobs["ppo", task, seed], [5, 200, top, top, top, top])
        for seed in (0, 1):  # sac: 300 ± 0, still rising
            _fake_run(jobs["sac", task, seed], [5, 100, 150, 200, 250, 300])
    _fake_run(jobs["tdmpc2", "stand", 0], [5, 600, 700], finished=False)
    table = build_table(preset, list(jobs.values()))
    stand = table["tasks"]["stand"]
    assert table["ours"] == "ppo" and table["baselines"] == ["sac", "tdmpc2"]
    ppo = stand["cells"]["ppo"]
    assert ppo["return_mean"] == 450 and ppo["conv_steps"] == 4000  # the moving average lags
    # the partial tdmpc2 run is shown but not compared: the best baseline is sac's 300
    assert stand["improvement"]["return_pct"] == pytest.approx(50.0)
    assert stand["improvement"]["conv_pct"] is None  # sac has not converged
    markdown = format_markdown(table)
    assert "| 450.0 ± 10.0 | 300.0 ± 0.0 | 700.0 (partial, 2k/5k) | +50.0 |" in markdown
    assert "| **ppo** (ours) |" in markdown and "not run" in markdown  # tdmpc2 on walk
    assert table["average"]["ppo"] == {"return_mean": 450.0, "conv_steps": 4000.0}
    assert "tdmpc2" not in table["average"]


def test_convergence_is_compared_only_where_every_seed_converged_and_success_is_pooled(
    tmp_path,
):
    from hwm_zoo.leaderboard import build_table
    from hwm_zoo.leaderboard.plots import _mean_curve

    preset = tmp_path / "mine.yaml"
    preset.write_text(
        "agents: [ppo, sac]\ntasks: [stand]\nseeds: [0, 1, 2]\n"
        "steps: 5000\neval_every: 1000\neval_episodes: 1\nours: ppo\n"
    )
    preset = load_preset(str(preset))
    jobs = {(j.entry, j.seed): j for j in plan_jobs(preset, tmp_path / "out")}
    _fake_run(jobs["ppo", 0], [5, 900, 900, 900, 900, 900], last=(1.0, 3))  # at the bar at 1k
    for seed in (1, 2):  # never converge
        _fake_run(jobs["ppo", seed], [5, 5, 5, 5, 5, 5])
    for seed in (0, 1, 2):  # every seed at the bar from 3k
        _fake_run(jobs["sac", seed], [5, 5, 5, 900, 900, 900])
    stand = build_table(preset, list(jobs.values()))["tasks"]["stand"]
    ppo = stand["cells"]["ppo"]
    assert ppo["conv_steps"] == 1000 and (ppo["conv_seeds"], ppo["seeds_used"]) == (1, 3)
    assert stand["improvement"]["conv_pct"] is None  # 1 of 3 seeds is not faster than 3 of 3
    assert ppo["success_rate"] == pytest.approx(3 / 5)  # 3 of the 5 last episodes, not 1/3
    # a finished run still owed its final episodes is shown but not counted
    owed = [dataclasses.replace(j, final_eval_episodes=3) for j in jobs.values()]
    cells = build_table(preset, owed)["tasks"]["stand"]["cells"]
    assert [r["status"] for r in cells["ppo"]["runs"]] == ["finished"] + ["to evaluate again"] * 2
    assert cells["ppo"]["seeds_used"] == 1 and cells["sac"]["status"] == "to evaluate again"
    assert not cells["sac"]["counted"]
    # the curve averages the same seeds at every point: the steps all of them reached
    short = {"curve": {"step": [0, 1000], "return_mean": [1.0, 3.0]}}
    long = {"curve": {"step": [0, 1000, 2000], "return_mean": [3.0, 5.0, 9.0]}}
    steps, mean, std = _mean_curve([short, long])
    assert steps.tolist() == [0, 1000] and mean.tolist() == [2.0, 4.0] and std.tolist() == [1, 1]


def _train_log(job, rows):
    """A train.csv of (step, updates) episodes; agents without an updates column get None."""
    columns = "step,updates,wall_s" if rows[0][1] is not None else "step,wall_s"
    lines = [",".join(str(v) for v in (s, u, 1.0) if v is not None) for s, u in rows]
    (job.folder / "train.csv").write_text("\n".join([columns, *lines]) + "\n")


def test_status_reports_what_each_job_has_left_at_the_pace_measured(tmp_path, capsys):
    from hwm_agents.common.checkpoint import run_lock
    from hwm_zoo.leaderboard.status import format_status, sweep_status

    path = tmp_path / "mine.yaml"
    path.write_text(
        "agents: [ppo, tdmpc2]\ntasks: [stand]\nseeds: [0, 1, 2]\nsteps: 5000\n"
        "eval_every: 1000\neval_episodes: 1\n"
    )
    preset, out = load_preset(str(path)), tmp_path / "out"
    jobs = {(j.entry, j.seed): j for j in plan_jobs(preset, out)}
    _fake_run(jobs["ppo", 0], [5, 10, 20, 30, 40, 50])
    _train_log(jobs["ppo", 0], [(100, None), (5000, None)])
    _fake_run(jobs["tdmpc2", 0], [5, 10, 20, 30], finished=False)  # checkpoint at 3000
    _train_log(jobs["tdmpc2", 0], [(400, 0), (1000, 0), (1500, 1500), (3000, 3000)])
    _fake_run(jobs["tdmpc2", 1], [5, 10], finished=False)  # still in its seed phase
    _train_log(jobs["tdmpc2", 1], [(500, 0), (1000, 0)])
    for job, wall in (
        (jobs["ppo", 0], 500.0),
        (jobs["tdmpc2", 0], 200.0),
        (jobs["tdmpc2", 1], 3.0),
    ):
        record = json.loads((job.folder / "result.json").read_text())
        (job.folder / "result.json").write_text(json.dumps({**record, "wall_s": wall}))
    with run_lock(jobs["tdmpc2", 0].folder):
        rows = {(r["entry"], int(r["job"][-1])): r for r in sweep_status(list(jobs.values()))}
    assert [rows["ppo", s]["state"] for s in (0, 1)] == ["finished", "not started"]
    assert [rows["tdmpc2", s]["state"] for s in (0, 1, 2)] == ["running", "stopped", "not started"]
    assert sweep_status([jobs["tdmpc2", 0]])[0]["state"] == "stopped"  # the lock is released
    # ppo: 0.1 s a step from its first rollout; the unstarted seeds borrow it for all 5000
    assert rows["ppo", 0]["steps_left"] == 0 and rows["ppo", 0]["hours_left"] == 0
    assert rows["ppo", 1]["hours_left"] * 3600 == pytest.approx(500.0)
    # tdmpc2 seed 0: 200 s over the 2000 steps after its seed phase (to 1000), 2000 left
    assert rows["tdmpc2", 0]["s_per_step"] == pytest.approx(0.1)
    assert rows["tdmpc2", 0]["hours_left"] * 3600 == pytest.approx(200.0)
    # seed 1, still seeding, and seed 2 borrow seed 0's pace and seed phase
    assert rows["tdmpc2", 1]["paced_by"] == rows["tdmpc2", 2]["paced_by"] == "tdmpc2 on stand"
    assert rows["tdmpc2", 1]["hours_left"] * 3600 == pytest.approx(400.0)  # 4000 to train
    assert rows["tdmpc2", 2]["hours_left"] * 3600 == pytest.approx(400.0)

    assert main(["leaderboard", "--preset", str(path), "--out", str(out), "--status"]) == 0
    printed = capsys.readouterr().out
    assert "tdmpc2/stand/seed1  stopped" in printed and "not started" in printed
    assert "6 jobs: 1 finished, 2 stopped, 3 not started." in printed
    assert "21k env steps left in 5 jobs: about 0.6 hours of one job" in printed  # 2000 s
    assert not (out / "leaderboard.md").exists()  # nothing ran, nothing was written
    with pytest.raises(SystemExit):
        main(["leaderboard", "--preset", str(path), "--status", "--table-only"])
    assert "not allowed with argument --status" in capsys.readouterr().err
    # a finished job short of the final episodes asked for has its final evaluation left
    again = dataclasses.replace(jobs["ppo", 0], final_eval_episodes=3)
    (row,) = sweep_status([again])
    assert row["state"] == "to evaluate again" and row["steps_left"] == 0
    text = format_status([row], threads=1)
    assert "final eval" in text.splitlines()[1]
    assert text.endswith("0 env steps left; 1 finished job to evaluate again.")
