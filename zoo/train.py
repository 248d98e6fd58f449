"""One training job: an agent on an env for a step budget, evaluated periodically, resumable.

    hwm-zoo train tdmpc2 HWM-Stand-v0 --steps 50000 --out zoo/results/tdmpc2/stand/seed0 \
        --set planning=cpu --set model_size=1M

The job folder holds `checkpoint.*` (agent with its replay buffer, written atomically every
`--checkpoint-every` steps and at the end, where SAC's leaves the buffer out), `train.csv` (per
episode), `eval.csv` (every `--eval-every` steps: mean/std return and success over
`--eval-episodes` seeded episodes),
`result.json` (provenance: commit, command, config, package versions, hardware, wall time),
`curve.png` and, with `--video`, `eval.mp4` (one evaluation episode of the final agent).
Rerunning the same command resumes from the checkpoint (without `--set`, the folder's run keeps
its recorded settings); a finished job is skipped. A folder whose run is another job (agent, env,
seed or settings) is refused, and so is a budget below its checkpoint's step: both leave the
folder as it was.
A run resumed across sessions may span commits and machines: `result.json`'s `segments` lists
each stretch of steps with the commit, CPU and wall time it ran under.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym

import hwm_envs  # noqa: F401
from hwm_agents.common.agent import Agent
from hwm_agents.common.checkpoint import atomic_write_text, checkpoint_exists, run_lock
from hwm_agents.common.config import parse_overrides, to_dict
from hwm_agents.common.logging import CSVLogger, last_row, replace_last_row, truncate_log
from hwm_agents.common.provenance import provenance
from hwm_agents.registry import agent_class
from hwm_zoo.job_identity import comparable, job_mismatch, read_job_record

EVAL_SEED = 1_000_000  # evaluation episodes never reuse training seeds
# The per-step CSVs, each with how a resume at step n trims it: a row of train.csv or eval.csv
# carries the step count after the episode or evaluation it logs (those at n were written before
# the checkpoint), a row of steps.csv (the MetaWorld agent's) the count before the step it logs
# (the row at n was written after it), so steps.csv keeps only the rows below n.
LOGS = {"train.csv": 0, "eval.csv": 0, "steps.csv": 1}


def run_job(
    agent_name: str, env_id: str, steps: int, out: str | Path, **options: Any
) -> dict[str, Any]:
    """Train, evaluate and checkpoint; returns the result record (also in result.json).

    Options: overrides, seed, eval_every, eval_episodes, final_eval_episodes (the last
    evaluation's, at `steps`; default eval_episodes), checkpoint_every, progress, log (see
    `_run_job`). The job folder is locked while the job runs: a second process on the same
    folder is refused instead of interleaving checkpoints.
    """
    keys = ("eval_every", "eval_episodes", "final_eval_episodes", "checkpoint_every")
    budgets = [steps] + [options[k] for k in keys if options.get(k) is not None]
    if any(not isinstance(b, int) or isinstance(b, bool) or b < 1 for b in budgets):
        raise ValueError(
            "steps, eval_every, eval_episodes, final_eval_episodes and checkpoint_every must be "
            "integers >= 1"
        )
    out = Path(out)
    fresh = not out.exists()
    try:
        with run_lock(out):
            return _run_job(agent_name, env_id, steps, out, **options)
    except BaseException:
        if fresh and [p.name for p in out.iterdir()] == [".lock"]:  # refused before writing
            shutil.rmtree(out)
        raise


def _run_job(
    agent_name: str,
    env_id: str,
    steps: int,
    out: Path,
    *,
    overrides: dict[str, Any] | list[str] | None = None,
    seed: int = 0,
    eval_every: int = 5000,
    eval_episodes: int = 5,
    final_eval_episodes: int | None = None,
    checkpoint_every: int = 5000,
    progress: bool = False,
    log: Any = print,
) -> dict[str, Any]:
    values = parse_overrides(overrides) if isinstance(overrides, list) else dict(overrides or {})
    result_path = out / "result.json"
    record = read_job_record(result_path)  # a corrupt one is refused, naming the file
    if record is not None:
        if not comparable(values):  # no settings named: the folder's run keeps its own
            values = {**record.get("overrides", {}), **values}
        wrong = job_mismatch(record, agent_name, env_id, seed, values)
        if wrong:
            raise ValueError(f"{out}: {wrong}; choose another --out or the same job's settings")
        if record.get("finished") and record.get("steps") == steps:
            if not evaluated_enough(out, final_eval_episodes):
                return evaluate_again(agent_name, env_id, out, record, final_eval_episodes, log)
            log(f"{out}: finished already, skipped")
            return record
    ckpt = out / "checkpoint"
    # a record is written only beside a checkpoint: without one, starting over would replace the
    # recorded run's logs by another run's
    if record is not None and not checkpoint_exists(ckpt):
        raise ValueError(
            f"{out}: holds a run recorded to step {record.get('num_timesteps')}, but its "
            "checkpoint is gone, so it cannot resume; choose another --out (or remove the folder "
            "to start over)"
        )
    cls = agent_class(agent_name)
    env, eval_env = gym.make(env_id), gym.make(env_id)
    if checkpoint_exists(ckpt):
        agent: Agent = cls.load(ckpt, env)
        if agent.num_timesteps > steps:
            raise ValueError(
                f"{out}: its checkpoint is at step {agent.num_timesteps}, past the {steps} steps "
                "asked for; a job's budget cannot shrink (use its eval.csv rows up to that step, "
                "or another --out)"
            )
        for name, after_checkpoint in LOGS.items():
            truncate_log(out / name, agent.num_timesteps - after_checkpoint)
        log(f"{out}: resumed at step {agent.num_timesteps}")
        previous = record or {}
        wall = float(previous.get("wall_s", 0.0))
        segments = earlier_segments(previous, agent.num_timesteps)
    else:  # a fresh start: logs of a run killed before its first checkpoint would mix two runs
        agent = cls(env, seed=seed, **values)
        for name in (*LOGS, "result.json", "curve.png"):
            (out / name).unlink(missing_ok=True)
        wall, segments = 0.0, []
    origin = provenance()
    segment = {
        "from_step": agent.num_timesteps,
        "commit": origin["commit"],
        "cpu": origin["hardware"].get("cpu"),
    }
    out.mkdir(parents=True, exist_ok=True)
    evals = CSVLogger(out / "eval.csv")
    started = time.time()

    def evaluate() -> None:
        last = agent.num_timesteps >= steps
        episodes = (final_eval_episodes or eval_episodes) if last else eval_episodes
        row = evaluation_row(agent, eval_env, episodes, lambda: wall + time.time() - started)
        evals.log(row)
        log(row)

    def write_record(finished: bool) -> dict[str, Any]:
        now = {"to_step": agent.num_timesteps, "wall_s": round(time.time() - started, 1)}
        record = {
            "agent": agent_name,
            "env_id": env_id,
            "steps": steps,
            "seed": seed,
            "finished": finished,
            "num_timesteps": agent.num_timesteps,
            "wall_s": round(wall + time.time() - started, 1),
            "config": to_dict(agent.config),
            "overrides": values,
            **origin,
            "segments": [*segments, {**segment, **now}],
        }
        atomic_write_text(result_path, json.dumps(record, indent=1) + "\n")
        return record

    next_eval = (agent.num_timesteps // eval_every + 1) * eval_every
    next_ckpt = (agent.num_timesteps // checkpoint_every + 1) * checkpoint_every
    if agent.num_timesteps == 0:
        evaluate()

    while agent.num_timesteps < steps:
        agent.learn(min(next_eval, next_ckpt, steps), log_dir=out, progress=progress)
        if agent.num_timesteps >= next_eval or agent.num_timesteps >= steps:
            evaluate()
            next_eval += eval_every
        if next_ckpt <= agent.num_timesteps < steps:  # the last one is save_final's
            agent.save(ckpt)
            write_record(finished=False)
            next_ckpt += checkpoint_every
    save_final(agent, ckpt)
    record = write_record(finished=True)
    plot_curve(out)
    return record


def evaluation_row(
    agent: Agent, env: gym.Env, episodes: int, wall_s: Callable[[], float]
) -> dict[str, Any]:
    """One eval.csv row: `agent` evaluated on the fixed evaluation seeds over `episodes`, with
    the run's wall clock `wall_s()` read once the evaluation is done."""
    result = agent.evaluate(env, episodes, seed=EVAL_SEED)
    return {
        "step": agent.num_timesteps,
        "wall_s": round(wall_s(), 1),
        **{k: round(v, 3) for k, v in result.summary().items()},
    }


def final_episodes(out: str | Path) -> int:
    """How many episodes the last evaluation of job folder `out` ran (0: none logged)."""
    row = last_row(Path(out) / "eval.csv")
    return int(float(row.get("episodes") or 0)) if row else 0


def evaluated_enough(out: str | Path, final_eval_episodes: int | None) -> bool:
    """Whether a finished job's last evaluation ran the final episodes asked for (None: any)."""
    return not final_eval_episodes or final_episodes(out) >= final_eval_episodes


def evaluate_again(
    agent_name: str,
    env_id: str,
    out: Path,
    record: dict[str, Any],
    episodes: int,
    log: Callable[[Any], None],
) -> dict[str, Any]:
    """A finished job's last evaluation, run again from its final checkpoint over `episodes`
    (a preset that asks for more final episodes than the run used): the row it replaces, and
    the commit that ran it, go into result.json's `final_evaluation`."""
    ckpt, steps = out / "checkpoint", record["steps"]
    if not checkpoint_exists(ckpt):
        raise FileNotFoundError(
            f"{out}: its last evaluation ran {final_episodes(out)} episodes, fewer than the "
            f"{episodes} asked for, and its checkpoint is gone, so it cannot be evaluated again"
        )
    last = last_row(out / "eval.csv") or {}
    if int(float(last.get("step", -1))) != steps:
        raise ValueError(f"{out}/eval.csv: its last row is not at the finished step {steps}")
    env = gym.make(env_id)  # nothing trains here: the agent is evaluated on the env it loads on
    try:
        agent = agent_class(agent_name).load(ckpt, env)
        if agent.num_timesteps != steps:
            raise ValueError(f"{ckpt}: at step {agent.num_timesteps}, not the finished {steps}")
        started = time.time()
        # the row keeps the training run's clock, not this evaluation's
        row = evaluation_row(agent, env, episodes, lambda: float(last["wall_s"]))
    finally:
        env.close()
    replaced = replace_last_row(out / "eval.csv", row)
    record["final_evaluation"] = {
        "episodes": episodes,
        "replaced": replaced,
        "commit": provenance()["commit"],
        "wall_s": round(time.time() - started, 1),
    }
    atomic_write_text(out / "result.json", json.dumps(record, indent=1) + "\n")
    plot_curve(out)
    log(f"{out}: finished; its last evaluation ran again over {episodes} episodes: {row}")
    return record


def save_final(agent: Agent, ckpt: Path) -> None:
    """A finished job's checkpoint, without the replay buffer where the agent refills it on
    resume (SAC's: 100 MB at 200k steps, against 3.7 MB for networks and optimizers);
    the others keep theirs, since they would update at once from an empty one."""
    if agent.REFILLS_BUFFER_ON_RESUME:
        agent.save(ckpt, include_buffer=False)  # type: ignore[call-arg]
    else:
        agent.save(ckpt)


def earlier_segments(record: dict[str, Any], resumed_at: int) -> list[dict[str, Any]]:
    """The segments of a resumed run's record, cut at the checkpoint it resumes from (steps
    after it are redone). A record written before segments were kept becomes one segment
    attributed to its last writer, marked as such."""
    segments = record.get("segments")
    if segments is None:
        if not record:
            return []
        hardware = record.get("hardware") or {}
        segments = [
            {
                "from_step": 0,
                "to_step": record.get("num_timesteps", resumed_at),
                "commit": record.get("commit"),
                "cpu": hardware.get("cpu"),
                "wall_s": record.get("wall_s"),
                "note": "before segments were recorded: commit and cpu are the last writer's",
            }
        ]
    kept = [dict(s) for s in segments if s["from_step"] < resumed_at]
    if kept:
        kept[-1]["to_step"] = min(kept[-1]["to_step"], resumed_at)
    return kept


def plot_curve(out: str | Path) -> Path | None:
    """eval.csv → curve.png (mean ± std of the evaluation return over env steps)."""
    import csv

    out = Path(out)
    with open(out / "eval.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [int(r["step"]) for r in rows]
    y = [float(r["return_mean"]) for r in rows]
    s = [float(r["return_std"]) for r in rows]
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    ax.plot(x, y)
    ax.fill_between(
        x,
        [a - b for a, b in zip(y, s, strict=True)],
        [a + b for a, b in zip(y, s, strict=True)],
        alpha=0.25,
    )
    ax.set_xlabel("env steps")
    ax.set_ylabel("eval return")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = out / "curve.png"
    fig.savefig(path)
    plt.close(fig)
    return path


def record_video(agent_name: str, env_id: str, out: str | Path) -> Path:
    """One deterministic evaluation episode of the job's final checkpoint, as `out/eval.mp4`
    (kept if it exists). Rendering is headless: MUJOCO_GL defaults to egl."""
    path = Path(out) / "eval.mp4"
    if path.is_file():
        return path
    os.environ.setdefault("MUJOCO_GL", "egl")
    from hwm_envs.wrappers import record_episode

    env = gym.make(env_id, render_mode="rgb_array")
    agent = agent_class(agent_name).load(Path(out) / "checkpoint", env)
    agent.reset()
    record_episode(env, path, lambda obs: agent.act(obs, deterministic=True), seed=EVAL_SEED)
    env.close()
    return path
