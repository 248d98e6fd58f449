"""The head-to-head table from the job folders: return, success, steps to convergence.

It reads only what the jobs wrote (`result.json`, `eval.csv`, `error.txt`) and the reference
rows (`reference`), so it can be rebuilt at any time. The layout is the paper's Table 1: a group
of rows per task (one per metric), a column per entry, then the reference columns (the
pretrained experts, `ours`'s plan alone) and the improvement of `ours` over the best baseline.
Only finished runs count; partial ones are shown and marked.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hwm_agents.common.checkpoint import atomic_write_text
from hwm_agents.common.provenance import provenance
from hwm_zoo.leaderboard.config import BAR_OF, ENV_ID_OF, Job, Preset, budget_text, steps_text
from hwm_zoo.leaderboard.reference import expert_reference

SMOOTHING = 3  # evaluations in the trailing moving average of the convergence rule
TOLERANCE = 0.05  # of the task's success bar: 40 return on stand, 30 on door
RELATIVE_TOLERANCE = 0.1  # of the plateau's own level, where that is tighter than TOLERANCE


def steps_to_convergence(steps: list[int], returns: list[float], bar: float) -> int | None:
    """The leaderboard's one definition of steps to convergence (docs/leaderboard.md, "The table").

    1. The first evaluation step from which the mean evaluation return stays at or above the
       success bar through the last evaluation: a run that reached the bar and fell back (the
       MetaWorld variants start above the door's bar from their experts) has not converged there.
    2. Otherwise the first step from which the trailing 3-evaluation moving average of the
       return stays within 5% of the bar (40 on stand) and within 10% of its final value,
       provided that plateau spans at least two evaluations and its final value lies more
       than 5% of the bar above the first evaluation: the last point alone is not a plateau,
       and a curve that never rose has not converged, it has not started. (The rise is
       measured in the task's units, so that noise around a return near zero is not a
       plateau; the 10% keeps a low curve that is still doubling, 25 → 51 on the door's bar
       of 600, from counting as flat.)
    3. Otherwise None (printed "—").
    """
    if len(steps) != len(returns):
        raise ValueError(f"{len(steps)} steps but {len(returns)} returns")
    above = len(returns)
    while above > 0 and returns[above - 1] >= bar:
        above -= 1
    if above < len(returns):
        return steps[above]
    if len(returns) < SMOOTHING + 1:
        return None
    smooth = [
        float(np.mean(returns[max(0, i - SMOOTHING + 1) : i + 1])) for i in range(len(returns))
    ]
    final, rise = smooth[-1], TOLERANCE * abs(bar)
    if final - returns[0] <= rise:
        return None
    tolerance = min(rise, RELATIVE_TOLERANCE * abs(final))
    start = len(smooth) - 1
    while start > 0 and abs(smooth[start - 1] - final) <= tolerance:
        start -= 1
    return steps[start] if start < len(smooth) - 1 else None


def read_curve(folder: Path) -> list[dict[str, float]]:
    path = folder / "eval.csv"
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def read_run(job: Job) -> dict[str, Any]:
    """One job's state on disk: status, progress, its final evaluation and convergence."""
    record = job.record() or {}
    curve = read_curve(job.folder)
    finished = bool(record.get("finished")) and record.get("steps") == job.steps
    if finished:
        # a finished run whose last evaluation ran fewer episodes than the preset's final one
        # is shown but not counted until that evaluation has run (a sweep reruns it)
        status = "finished" if job.evaluated() else "to evaluate again"
    elif (job.folder / "error.txt").is_file():
        status = "failed"
    else:
        status = "partial" if curve else "missing"
    last = curve[-1] if curve else {}
    steps = [int(row["step"]) for row in curve]
    return {
        "seed": job.seed,
        "status": status,
        "folder": str(job.folder),
        "steps_done": int(record.get("num_timesteps", steps[-1] if steps else 0)),
        "return_mean": last.get("return_mean"),
        "success_rate": last.get("success_rate"),
        "episodes": int(last["episodes"]) if "episodes" in last else None,
        "conv_steps": steps_to_convergence(
            steps, [row["return_mean"] for row in curve], BAR_OF[job.task]
        ),
        "wall_s": record.get("wall_s"),
        "curve": {"step": steps, "return_mean": [row["return_mean"] for row in curve]},
    }


SHOWN = ("partial", "failed", "to evaluate again")  # runs shown, marked, when none finished


def _finished_and_shown(runs: list[dict[str, Any]]) -> tuple[list[dict], list[dict]]:
    """The finished runs, and the shown ones that have an evaluation."""
    finished = [r for r in runs if r["status"] == "finished"]
    return finished, [r for r in runs if r["status"] in SHOWN and r["curve"]["step"]]


def used_runs(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The runs a cell (and its curve) is computed from: the finished seeds, else the shown
    ones with an evaluation."""
    finished, shown = _finished_and_shown(runs)
    return finished or shown


def _summary(entry: str, task: str, budget: int, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean ± population std (ddof 0) over the finished seeds (or, marked, over partial ones
    when none finished); success pooled over their last evaluations' episodes."""
    finished, partial = _finished_and_shown(runs)
    use = finished or partial
    failed = any(r["status"] == "failed" for r in runs)
    again = any(r["status"] == "to evaluate again" for r in runs)
    status = (
        "finished"
        if len(finished) == len(runs)
        else "some finished"
        if finished
        else "failed"
        if failed
        else "to evaluate again"
        if again
        else "partial"
        if partial
        else "not run"
    )
    cell: dict[str, Any] = {
        "entry": entry,
        "task": task,
        "budget": budget,
        "status": status,
        "counted": bool(finished),
        "seeds": len(runs),
        "seeds_finished": len(finished),
        "runs": runs,
    }
    if use:
        returns = [r["return_mean"] for r in use]
        convs = [r["conv_steps"] for r in use if r["conv_steps"] is not None]
        episodes = [r["episodes"] or 1 for r in use]  # (a log without the column: one each)
        successes = sum(r["success_rate"] * n for r, n in zip(use, episodes, strict=True))
        cell.update(
            return_mean=float(np.mean(returns)),
            return_std=float(np.std(returns)) if len(use) > 1 else None,
            success_rate=successes / sum(episodes),
            conv_steps=float(np.mean(convs)) if convs else None,
            conv_seeds=len(convs),
            seeds_used=len(use),
            progress=min(r["steps_done"] for r in use),
        )
    return cell


def _converged_everywhere(cell: dict[str, Any]) -> bool:
    return cell.get("conv_steps") is not None and cell["conv_seeds"] == cell["seeds_used"]


def _improvement(ours: float | None, best: float | None, higher_is_better: bool) -> float | None:
    if ours is None or best is None or best == 0:
        return None
    return 100.0 * ((ours - best) if higher_is_better else (best - ours)) / abs(best)


def build_table(
    preset: Preset, jobs: list[Job], plans: dict[str, dict[str, Any]] | None = None
) -> dict[str, Any]:
    """Everything the table shows, as plain data (what leaderboard.json holds). `plans`: the
    plan-alone rows by task (`reference.evaluate_plan_references`)."""
    baselines = preset.baseline_entries()
    experts = expert_reference() if preset.reference_experts else {}
    plans = plans or {}
    tasks: dict[str, Any] = {}
    for task in preset.tasks:
        cells = {}
        for entry in preset.agents:
            mine = [j for j in jobs if j.entry == entry and j.task == task]
            cells[entry] = _summary(entry, task, mine[0].steps, [read_run(j) for j in mine])
        row: dict[str, Any] = {
            "env_id": ENV_ID_OF[task],
            "bar": BAR_OF[task],
            "cells": cells,
            "expert": experts.get(task),
            "plan_alone": plans.get(task),
        }
        if preset.ours_entry:
            counted = [cells[b] for b in baselines if cells[b]["counted"]]
            ours = cells[preset.ours_entry] if cells[preset.ours_entry]["counted"] else {}
            best_return = max((c["return_mean"] for c in counted), default=None)
            # steps to convergence compare only entries that converged on every seed counted:
            # a mean over the seeds that converged would credit an entry whose others did not
            converged = [c["conv_steps"] for c in counted if _converged_everywhere(c)]
            row["improvement"] = {
                "return_pct": _improvement(ours.get("return_mean"), best_return, True),
                "conv_pct": _improvement(
                    ours.get("conv_steps") if ours and _converged_everywhere(ours) else None,
                    min(converged, default=None),
                    False,
                ),
            }
        tasks[task] = row
    return {
        "preset": preset.name,
        "budget": budget_text(preset),
        "ours": preset.ours_entry,
        "baselines": list(baselines),
        "agents": list(preset.agents),
        "tasks": tasks,
        "average": _average(preset, tasks),
        **provenance(),
    }


def _average(preset: Preset, tasks: dict[str, Any]) -> dict[str, Any]:
    """Per entry, the mean over tasks of return and convergence (only when every task counts)."""
    if len(preset.tasks) < 2:
        return {}
    average = {}
    for entry in preset.agents:
        cells = [tasks[t]["cells"][entry] for t in preset.tasks]
        if all(c["counted"] for c in cells):
            convs = [c["conv_steps"] for c in cells]
            average[entry] = {
                "return_mean": float(np.mean([c["return_mean"] for c in cells])),
                "conv_steps": None if None in convs else float(np.mean(convs)),
            }
    return average


def _return_cell(cell: dict[str, Any]) -> str:
    if "return_mean" not in cell:
        return cell["status"]
    text = f"{cell['return_mean']:.1f}"
    if cell["return_std"] is not None:
        text += f" ± {cell['return_std']:.1f}"
    if not cell["counted"]:
        text += f" ({cell['status']}, {steps_text(cell['progress'])}/{steps_text(cell['budget'])})"
    elif cell["seeds_finished"] < cell["seeds"]:
        text += f" ({cell['seeds_finished']}/{cell['seeds']} seeds)"
    return text


def _conv_cell(cell: dict[str, Any]) -> str:
    if cell.get("conv_steps") is None:
        return "—" if "return_mean" in cell else ""
    used = cell["seeds_used"]
    partial = f" ({cell['conv_seeds']}/{used})" if cell["conv_seeds"] < used else ""
    return steps_text(cell["conv_steps"]) + partial


def _pct(value: float | None) -> str:
    return "—" if value is None else f"{value:+.1f}"


def _reference_cells(ref: dict[str, Any] | None) -> tuple[str, str]:
    """A reference row's return and success cells."""
    if not ref:
        return "—", ""
    return f"{ref['return_mean']:.1f} ± {ref['return_std']:.1f}", f"{ref['success_rate']:.0%}"


def format_markdown(table: dict[str, Any]) -> str:
    """The table in the paper's Table 1 layout: a group of metric rows per task."""
    entries, ours = table["agents"], table["ours"]
    rows = table["tasks"].values()
    experts = [t["expert"] for t in rows if t["expert"]]
    plans = any(t.get("plan_alone") for t in rows)
    header = [f"**{e}** (ours)" if e == ours else e for e in entries]
    if experts:
        budgets = " / ".join(
            sorted({steps_text(x["training_steps"]) for x in experts if x["training_steps"]})
        )
        header.append(
            f"expert (pretrained, PPO {budgets} steps)" if budgets else "expert (pretrained, PPO)"
        )
    if plans:
        header.append(f"{ours} plan alone (Σ wᵢπᵢ, no learning)")
    if ours:
        header.append("Imp. (%)")
    lines = ["| task | metric | " + " | ".join(header) + " |", "|" + "---|" * (len(header) + 2)]

    def add(
        task: str,
        metric: str,
        cells: list[str],
        references: tuple[str, str] = ("", ""),
        imp: str = "",
    ) -> None:
        cells = (
            cells
            + ([references[0]] if experts else [])
            + ([references[1]] if plans else [])
            + ([imp] if ours else [])
        )
        lines.append(f"| {task} | {metric} | " + " | ".join(cells) + " |")

    first = next(iter(rows))["cells"]
    seeds = first[entries[0]]["seeds"]
    add(
        "budget",
        f"env steps per run × {seeds} seed{'s' * (seeds > 1)}",
        [steps_text(first[e]["budget"]) for e in entries],
    )
    for task, row in table["tasks"].items():
        cells, imp = row["cells"], row.get("improvement", {})
        (expert_return, expert_success), (plan_return, plan_success) = (
            _reference_cells(row["expert"]),
            _reference_cells(row.get("plan_alone")),
        )
        add(
            f"**{task}** (bar {row['bar']:g})",
            "return ± std ↑",
            [_return_cell(cells[e]) for e in entries],
            (expert_return, plan_return),
            _pct(imp.get("return_pct")),
        )
        add(
            "",
            "success",
            [
                f"{cells[e]['success_rate']:.0%}" if "success_rate" in cells[e] else ""
                for e in entries
            ],
            (expert_success, plan_success),
        )
        add(
            "",
            "steps to convergence ↓",
            [_conv_cell(cells[e]) for e in entries],
            imp=_pct(imp.get("conv_pct")),
        )
    average = table["average"]
    if average:
        add(
            "**average**",
            "return ↑",
            [f"{average[e]['return_mean']:.1f}" if e in average else "" for e in entries],
        )
        add(
            "",
            "steps to convergence ↓",
            [
                steps_text(average[e]["conv_steps"])
                if average.get(e, {}).get("conv_steps") is not None
                else ""
                for e in entries
            ],
        )
    return "\n".join(lines) + "\n"


NOTES = """
Return: the mean evaluation return of the run's last evaluation (deterministic actions, fixed
seeds, over the last evaluation's episodes given above), then mean ± std over seeds (the
population std, ddof 0; no ± with one seed). Success: the share of those episodes, over all
seeds, whose return reached the task's bar. Steps to convergence: the first evaluation from which
the mean return stays at or above the bar, else (with at least 4 evaluations) the first step from
which the 3-evaluation moving average (over fewer at the curve's start) stays within 5% of the
bar and 10% of its final value (at least two evaluations in that plateau, whose final value must
lie more than 5% of the bar above the first evaluation), else "—"; averaged over the seeds that
converged ("(k/n)": only k of n did), and compared in Imp. only between entries that converged
on every seed. Only finished runs count; "(partial, 20k/50k)" marks a cell computed from
unfinished runs, and "to evaluate again" a finished run whose last evaluation has not yet run
the preset's final episodes; the improvement and the average leave both out.
"""


def format_notes(table: dict[str, Any]) -> str:
    notes = [table["budget"], " ".join(NOTES.split())]
    experts = [t["expert"] for t in table["tasks"].values() if t["expert"]]
    if experts:
        notes.append(
            "Expert: a pretrained PPO policy of the expert library, measured by `hwm-zoo "
            "experts --record` (each expert's model card; ± std over its "
            f"{experts[0]['episodes']} evaluation episodes, one policy); a reference "
            "for scale, not a baseline."
        )
    plans = [t["plan_alone"] for t in table["tasks"].values() if t.get("plan_alone")]
    if plans:
        notes.append(
            f"Plan alone: the frozen experts composed by {table['ours']}'s semantic "
            "weights, a = Σ wᵢπᵢ(s), with its plan stepping and replanning but no gate "
            "and no TD-MPC2 (`hwm_agents.hierarchical.PlanPolicy`, its settings for the "
            f"task; {plans[0]['episodes']} episodes on the agents' evaluation seeds): "
            "what the agent's guidance starts from before it learns."
        )
    if table["ours"]:
        notes.append(
            f"Imp. (%): {table['ours']} against the best of "
            f"{', '.join(table['baselines'])} (return: higher is better; steps to "
            f"convergence: lower is better)."
        )
    failed = [
        (task, r)
        for task, row in table["tasks"].items()
        for cell in row["cells"].values()
        for r in cell["runs"]
        if r["status"] == "failed"
    ]
    if failed:
        notes.append(
            "Failed (the traceback is in each folder's error.txt; rerunning retries):\n"
            + "\n".join(f"- {r['folder']}" for _, r in failed)
        )
    return "\n\n".join(notes) + "\n"


def _csv_rows(table: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for task, row in table["tasks"].items():
        for cell in row["cells"].values():
            rows.append(
                {
                    "task": task,
                    "entry": cell["entry"],
                    "kind": "agent",
                    **{
                        k: cell.get(k)
                        for k in (
                            "status",
                            "budget",
                            "seeds",
                            "seeds_finished",
                            "return_mean",
                            "return_std",
                            "success_rate",
                            "conv_steps",
                            "conv_seeds",
                            "progress",
                        )
                    },
                }
            )
        if row["expert"]:
            expert = row["expert"]
            rows.append(
                {
                    "task": task,
                    "entry": f"expert:{expert['expert']}",
                    "kind": "reference",
                    "status": "pretrained",
                    "budget": expert["training_steps"],
                    "seeds": 1,
                    "seeds_finished": 1,
                    **{k: expert[k] for k in ("return_mean", "return_std", "success_rate")},
                }
            )
        if row.get("plan_alone"):
            plan = row["plan_alone"]
            rows.append(
                {
                    "task": task,
                    "entry": f"plan_alone:{table['ours']}",
                    "kind": "reference",
                    "status": "no learning",
                    "budget": 0,
                    "seeds": 1,
                    "seeds_finished": 1,
                    **{k: plan[k] for k in ("return_mean", "return_std", "success_rate")},
                }
            )
    return rows


def write_table(table: dict[str, Any], out: str | Path) -> str:
    """leaderboard.md, .csv and .json in `out`; returns the markdown."""
    out = Path(out)
    markdown = (
        f"# Leaderboard: preset {table['preset']}\n\n"
        + format_markdown(table)
        + "\n"
        + format_notes(table)
    )
    atomic_write_text(out / "leaderboard.md", markdown)
    buffer = io.StringIO()
    rows = _csv_rows(table)
    writer = csv.DictWriter(buffer, list(rows[0]), extrasaction="ignore")
    writer.writeheader()
    writer.writerows(
        {
            k: ("" if v is None or (isinstance(v, float) and math.isnan(v)) else v)
            for k, v in row.items()
        }
        for row in rows
    )
    atomic_write_text(out / "leaderboard.csv", buffer.getvalue())
    atomic_write_text(out / "leaderboard.json", json.dumps(table, indent=1) + "\n")
    return markdown
