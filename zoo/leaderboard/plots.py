"""Learning curves per task: mean ± std over seeds per entry, the success bar, the expert."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hwm_zoo.leaderboard.table import used_runs


def _mean_curve(runs: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps, mean and std over the seeds, at the evaluation steps every one of them reached
    (so that each point averages the same seeds the table does)."""
    curves = [dict(zip(r["curve"]["step"], r["curve"]["return_mean"], strict=True)) for r in runs]
    steps = sorted(set.intersection(*(set(c) for c in curves)))
    values = [[c[s] for c in curves] for s in steps]
    return (
        np.array(steps),
        np.array([np.mean(v) for v in values]),
        np.array([np.std(v) for v in values]),
    )


def plot_task(table: dict[str, Any], task: str, path: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    row = table["tasks"][task]
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    largest, smallest = 0, None
    for entry, cell in row["cells"].items():
        runs = used_runs(cell["runs"])
        if not runs:
            continue
        steps, mean, std = _mean_curve(runs)
        label = entry + ("" if cell["counted"] else f" ({cell['status']})")
        (line,) = ax.plot(steps, mean, label=label, linestyle="-" if cell["counted"] else "--")
        ax.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.2)
        largest = max(largest, int(steps[-1]))
        positive = steps[steps > 0]
        if positive.size:
            smallest = min(smallest or positive[0], int(positive[0]))
    ax.axhline(row["bar"], color="black", linestyle=":", label=f"success bar {row['bar']:g}")
    if row["expert"]:
        ax.axhline(
            row["expert"]["return_mean"],
            color="grey",
            linestyle="-.",
            label=f"expert {row['expert']['expert']} (pretrained PPO)",
        )
    if smallest and largest / smallest >= 20:  # budgets of different scales: show them all
        ax.set_xscale("symlog", linthresh=smallest)
        ax.set_xlim(0, largest * 1.1)
    ax.set_xlabel("env steps")
    ax.set_ylabel("eval return")
    ax.set_title(f"{row['env_id']} — preset {table['preset']} (mean ± std over seeds)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_curves(table: dict[str, Any], out: str | Path) -> list[Path]:
    """`curves_<task>.png` in `out` for every task of the table."""
    return [plot_task(table, task, Path(out) / f"curves_{task}.png") for task in table["tasks"]]
