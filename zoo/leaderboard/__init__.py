"""The zoo leaderboard: one command trains, evaluates and tabulates a preset, reproducibly.

    hwm-zoo leaderboard --preset quick                      # `make leaderboard`
    hwm-zoo leaderboard --preset cpu --agents tdmpc2 ppo --tasks stand walk --seeds 0 1
    hwm-zoo leaderboard --preset paper --backend ray --address head-node:6379

Every run is an independent job `(entry, task, seed, budget, overrides)` in
`<out>/<entry>/<task>/seed<k>/`, run by `hwm_zoo.train.run_job`: a finished job is skipped, an
interrupted one resumes from its checkpoint, a failing one leaves `error.txt` and the sweep goes
on. Then `leaderboard.md`/`.csv`/`.json` and `curves_<task>.png` are written to `<out>`, with
the reference columns (`reference`: the pretrained experts, and the MetaWorld plan alone, which
the leaderboard evaluates itself in a few episodes).

Modules: `config` (presets, entries, jobs), `runner` (the local and Ray backends), `table`
(aggregation, steps to convergence, the formats), `reference` (the reference columns), `plots`
(learning curves), `status` (what a sweep has left to run, and about how long it will take).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from hwm_zoo.leaderboard.config import (
    Job,
    LeaderboardError,
    Preset,
    budget_text,
    entry_names,
    load_preset,
    plan_jobs,
    preset_names,
    sweep_folder,
    table_preset,
    with_choices,
)
from hwm_zoo.leaderboard.table import build_table, steps_to_convergence, write_table

__all__ = [
    "BACKENDS",
    "Job",
    "LeaderboardError",
    "Preset",
    "build_table",
    "entry_names",
    "load_preset",
    "plan_jobs",
    "preset_names",
    "run_leaderboard",
    "steps_to_convergence",
    "sweep_folder",
    "table_preset",
    "with_choices",
]

BACKENDS = ("local", "ray")


class SweepDisplay:
    """A bar for the sweep (jobs done / total) and one per running job (env steps at its last
    evaluation); with `enabled=False` (no terminal), a line per job event instead."""

    def __init__(
        self, jobs: list[Job], done: int, enabled: bool, log: Callable[[str], Any]
    ) -> None:
        self.enabled, self.log = enabled, log
        self.budgets = {job.key: job.steps for job in jobs}
        self.bars: dict[str, Any] = {}
        self.lines: dict[str, int] = {}  # the terminal line of each running job's bar
        self.sweep = None
        if enabled:
            from tqdm import tqdm

            self.tqdm = tqdm
            self.sweep = tqdm(
                total=len(jobs),
                initial=done,
                desc="sweep",
                unit="job",
                position=0,
                dynamic_ncols=True,
            )

    def write(self, text: str) -> None:
        (self.tqdm.write if self.enabled else self.log)(text)

    def message(self, key: str, message: Any) -> None:
        """A worker's message: `started`, an evaluation row, or a line from `run_job`."""
        if message == "started" and self.enabled:
            line = min(set(range(1, len(self.bars) + 2)) - set(self.lines.values()))
            self.lines[key] = line
            self.bars[key] = self.tqdm(
                total=self.budgets[key],
                desc=key,
                unit="step",
                position=line,
                leave=False,
                dynamic_ncols=True,
            )
        elif isinstance(message, dict) and "step" in message and key in self.bars:
            bar = self.bars[key]
            bar.n = int(message["step"])
            bar.set_postfix(eval_return=f"{message['return_mean']:.1f}")
        elif message == "started" or not isinstance(message, dict):
            self.write(f"[{key}] {message}")

    def finished(self, outcome: dict[str, Any]) -> dict[str, Any]:
        bar = self.bars.pop(outcome["job"], None)
        self.lines.pop(outcome["job"], None)
        if bar is not None:
            bar.close()
        if self.sweep is not None:
            self.sweep.update(1)
        wall = f" ({outcome['wall_s']:.0f} s)" if outcome["wall_s"] is not None else ""
        error = f": {outcome['error']}" if outcome["error"] else ""
        self.write(f"[{outcome['job']}] {outcome['status']}{wall}{error}")
        return outcome

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()
        if self.sweep is not None:
            self.sweep.close()


def run_leaderboard(
    preset: Preset,
    out: str | Path | None = None,
    *,
    backend: str = "local",
    address: str | None = None,
    workers: int | None = None,
    run: bool = True,
    progress: bool = True,
    log: Callable[[str], Any] = print,
    table: Preset | None = None,
) -> dict[str, Any]:
    """Run the preset's unfinished jobs on `backend`, then write the table and the plots.

    `out` defaults to `results/<preset>`; `workers` (local backend) to the CPU count divided by
    the preset's threads per job; `run=False` trains nothing and rebuilds the table (the plan
    alone is still measured where it is missing or stale: evaluation episodes only). `table`
    (default: `preset`) is the preset whose jobs the table shows (`table_preset`): the command
    line narrows which jobs run, not the table, so a sweep of one agent or seed into a preset's
    folder does not replace that folder's whole table by a one-column one. Returns the table
    data, its markdown, the jobs' outcomes and the folder. Nothing is written before every name
    and config has been checked and the backend is reachable.
    """
    from hwm_agents.common.provenance import hardware
    from hwm_zoo.leaderboard.plots import plot_curves
    from hwm_zoo.leaderboard.reference import evaluate_plan_references
    from hwm_zoo.leaderboard.runner import connect_ray, run_local, run_ray

    if backend not in BACKENDS:
        raise LeaderboardError(f"unknown backend {backend!r}; valid: {', '.join(BACKENDS)}")
    if address and backend != "ray":
        raise LeaderboardError("--address is for --backend ray")
    if workers is not None and workers < 1:
        raise LeaderboardError(f"--workers must be >= 1, got {workers}")
    out = sweep_folder(preset, out)
    jobs = plan_jobs(preset, out)
    if not run and not any(job.folder.is_dir() for job in jobs):  # a mistyped --out, say
        raise LeaderboardError(f"{out}: holds no job of this sweep; nothing to tabulate")
    todo = [job for job in jobs if not job.done()] if run else []
    log(budget_text(preset))
    if run:
        log(
            f"{len(jobs)} job{'s' * (len(jobs) > 1)} in {out}/: {len(jobs) - len(todo)} finished "
            f"already (skipped), {len(todo)} to run on the {backend} backend"
        )
    outcomes: list[dict[str, Any]] = []
    if todo:
        ray, started = connect_ray(address) if backend == "ray" else (None, False)
        display = SweepDisplay(jobs, len(jobs) - len(todo), progress, log)
        try:
            if ray is not None:
                outcomes = [display.finished(o) for o in run_ray(todo, ray)]
            else:
                count = workers or max(1, int(hardware()["cpu_count"]) // preset.threads_per_job)
                outcomes = [
                    display.finished(o)
                    for o in run_local(todo, min(count, len(todo)), display.message)
                ]
        finally:
            display.close()
            if started:
                ray.shutdown()
    shown = table or preset
    plans = evaluate_plan_references(shown, out, log=log)
    data = build_table(shown, jobs if table is None else plan_jobs(shown, out), plans)
    markdown = write_table(data, out)
    plot_curves(data, out)
    return {"table": data, "markdown": markdown, "outcomes": outcomes, "out": out}
