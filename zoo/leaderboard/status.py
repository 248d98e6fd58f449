"""What a sweep has left to run (`hwm-zoo leaderboard --status`): each job's state, the env
steps it still needs and, at the pace its runs have measured, about how long they will take.

A preset like `door` is tens of core-hours; whoever plans the next session needs the hours left
per job, not a table of returns. It reads only what the jobs wrote (`result.json`, `train.csv`,
the run lock) and trains nothing.

The pace is a run's wall clock (evaluations included) over its steps past the seed phase: the
seed phase (no updates yet, `train.csv`'s `updates` column) costs seconds where training costs
hours, so counting it would make a short run look fast. A job with no pace of its own borrows
the mean pace (and seed phase) of the runs of its entry on its task, else of its entry, else of
its agent on its task. Paces measured beside other jobs on shared cores are slower than alone.
"""

from __future__ import annotations

import csv
from typing import Any

from hwm_agents.common.checkpoint import run_locked
from hwm_zoo.leaderboard.config import Job, steps_text
from hwm_zoo.leaderboard.table import read_run

STATES = (
    "finished",
    "to evaluate again",
    "to record",
    "running",
    "stopped",
    "failed",
    "not started",
)


def seed_phase_end(job: Job) -> int | None:
    """The last step of `job`'s seed phase as its `train.csv` shows it (the last episode with no
    update yet): 0 for agents that log no updates (PPO and SAC update from their first
    rollouts), None while no update has happened or nothing is logged."""
    path = job.folder / "train.csv"
    if not path.is_file():
        return None
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if rows and "updates" not in rows[0]:
        return 0
    seeded = [int(float(r["step"])) for r in rows if float(r["updates"]) == 0]
    if len(seeded) == len(rows):  # no update yet (or no episode)
        return None
    return seeded[-1] if seeded else 0


def job_status(job: Job) -> dict[str, Any]:
    """One job: its state, the steps done (at its last checkpoint) and left, its own pace."""
    run = read_run(job)
    done = run["steps_done"]  # 0 for a job not started
    complete = run["status"] in ("finished", "to evaluate again")  # trained its whole budget
    if complete:
        state = (
            "finished" if job.done() else "to record" if job.evaluated() else "to evaluate again"
        )
    elif run_locked(job.folder):
        state = "running"
    else:
        state = {"partial": "stopped", "failed": "failed"}.get(run["status"], "not started")
    seed_end = seed_phase_end(job) if done else None
    trained = done - seed_end if seed_end is not None else 0
    own = bool(run["wall_s"]) and trained > 0
    return {
        "job": job.key,
        "entry": job.entry,
        "agent": job.agent,
        "task": job.task,
        "state": state,
        "steps": job.steps,
        "steps_done": done,
        "steps_left": 0 if complete else job.steps - done,
        "seed_steps": seed_end if own else None,
        "s_per_step": run["wall_s"] / trained if own else None,
        "paced_by": "itself" if own else None,
    }


# where a job with no pace of its own borrows one, in order: the row keys that must match
BORROW_FROM = (
    (("entry", "task"), "{entry} on {task}"),
    (("entry",), "{entry} on other tasks"),
    (("agent", "task"), "{agent} agents on {task}"),
)


def _borrow(row: dict[str, Any], measured: list[dict[str, Any]]) -> None:
    """Give `row` the mean pace and seed phase of the first scope of BORROW_FROM with a
    measured run; leave it without one when none has."""
    for keys, label in BORROW_FROM:
        like = [r for r in measured if all(r[k] == row[k] for k in keys)]
        if like:
            row["s_per_step"] = sum(r["s_per_step"] for r in like) / len(like)
            row["seed_steps"] = round(sum(r["seed_steps"] for r in like) / len(like))
            row["paced_by"] = label.format(**row)
            return


def sweep_status(jobs: list[Job]) -> list[dict[str, Any]]:
    """Every job's status, with `hours_left` at its own pace or a borrowed one (None: no run
    it could borrow from has measured one)."""
    rows = [job_status(job) for job in jobs]
    measured = [r for r in rows if r["paced_by"] == "itself"]
    for row in rows:
        if row["paced_by"] is None:
            _borrow(row, measured)
        if row["s_per_step"] is None:
            row["hours_left"] = None
            continue
        to_train = row["steps_left"] - max(0, row["seed_steps"] - row["steps_done"])
        row["hours_left"] = max(0, to_train) * row["s_per_step"] / 3600
    return rows


def _estimate_cells(row: dict[str, Any]) -> tuple[str, str]:
    """The hours left and where their pace comes from; blank for a job with nothing left. A
    finished job short of its final episodes has only that evaluation left, which no pace
    measures (an evaluation's cost is not logged apart from training's)."""
    if row["state"] == "to evaluate again":
        return "final eval", ""
    if row["state"] == "to record":
        return "video", ""
    if not row["steps_left"]:
        return "", ""
    if row["hours_left"] is None:
        return "?", "no run measured"
    return f"{row['hours_left']:.1f}", row["paced_by"]


def format_status(rows: list[dict[str, Any]], threads: int) -> str:
    """The rows as an aligned text table, then the totals."""
    header = ("job", "state", "steps", "left", "hours left", "pace from")
    lines = [
        (
            r["job"],
            r["state"],
            f"{steps_text(r['steps_done'])}/{steps_text(r['steps'])}",
            steps_text(r["steps_left"]),
            *_estimate_cells(r),
        )
        for r in rows
    ]
    widths = [max(len(cells[i]) for cells in (header, *lines)) for i in range(len(header))]
    text = [
        "  ".join(cell.ljust(width) for cell, width in zip(cells, widths, strict=True)).rstrip()
        for cells in (header, *lines)
    ]
    counts = {state: sum(r["state"] == state for r in rows) for state in STATES}
    text += [
        "",
        f"{len(rows)} jobs: " + ", ".join(f"{n} {s}" for s, n in counts.items() if n) + ".",
        _work_left(rows, threads),
    ]
    return "\n".join(text)


def _plural(n: int, noun: str) -> str:
    return f"{n} {noun}{'s' * (n != 1)}"


def _work_left(rows: list[dict[str, Any]], threads: int) -> str:
    """The totals: env steps left, the hours they take at the paces known, the jobs with no
    pace, the finished jobs to evaluate again and the videos to record."""
    left = [r for r in rows if r["steps_left"]]
    known = [r["hours_left"] for r in left if r["hours_left"] is not None]
    parts = [f"{steps_text(sum(r['steps_left'] for r in left))} env steps left"]
    if left:
        parts[0] += f" in {_plural(len(left), 'job')}: " + (
            f"about {sum(known):.1f} hours of one job ({_plural(threads, 'torch thread')} "
            "each) at the paces measured"
            if known
            else "no run has measured a pace yet"
        )
    if known and len(known) < len(left):
        parts.append(f"{_plural(len(left) - len(known), 'job')} with no pace to go by")
    again = sum(r["state"] == "to evaluate again" for r in rows)
    if again:
        parts.append(f"{_plural(again, 'finished job')} to evaluate again")
    videos = sum(r["state"] == "to record" for r in rows)
    if videos:
        parts.append(f"{_plural(videos, 'video')} to record")
    return "; ".join(parts) + "."
