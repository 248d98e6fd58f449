"""Where a MetaWorld job's training episodes end: the plan steps each reached, and whether it fell.

On the door the experts are composed by a plan (walk → press → through), and the episodes that
fail fall at a hand-over between two of them. This reads a job folder's `train.csv` (one row per
episode) and `steps.csv` (the plan step and the weights every `step_log_every` steps) and prints,
per episode, the plan steps it went through (each named by its largest plan weight, with the
episode step at which it was first logged), whether it fell (terminated before the time limit)
and at which step of the plan; then the falls counted by plan step and per window of env steps.
Nothing is run: it reads CSVs.

    python tools/episode_phases.py zoo/results/reference/door/metaworld_anchored/door/seed0 \
        --from-step 5000
    python tools/episode_phases.py zoo/results/reference/door/metaworld_trust_region/door/seed0 \
        --from-step 5000 --window 5000
"""

from __future__ import annotations

import argparse
import csv
import json
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym

import hwm_envs  # noqa: F401  (registers the env ids a job's result.json names)
from hwm_zoo.leaderboard.config import steps_text


@dataclass(frozen=True)
class Episode:
    """One training episode: its last env step, return, length, and the plan steps it logged."""

    index: int
    end_step: int
    ret: float
    length: int
    fell: bool
    phases: tuple[tuple[int, str, int], ...]  # (plan step, its expert, episode step first seen)

    @property
    def last_phase(self) -> str:
        """The plan step the episode ended in, as `index:expert` (`?` when none was logged)."""
        if not self.phases:
            return "?"
        step, expert, _ = self.phases[-1]
        return f"{step}:{expert}"


def _expert(row: dict[str, str]) -> str:
    """The expert with the largest plan weight w in a steps.csv row."""
    weights = {
        k[2:]: float(v)
        for k, v in row.items()
        if k.startswith("w_") and not k.startswith("w_tilde_") and v
    }
    return max(weights, key=weights.__getitem__) if weights else "?"


def read_episodes(folder: Path, max_episode_steps: int | None = None) -> list[Episode]:
    """The job's episodes from its train.csv and steps.csv. An episode fell when it ended before
    `max_episode_steps` (default: the time limit of the env that result.json names)."""
    train, steps_path = folder / "train.csv", folder / "steps.csv"
    for path in (train, steps_path):
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing: is {folder} a MetaWorld job's folder?")
    if max_episode_steps is None:
        env_id = json.loads((folder / "result.json").read_text())["env_id"]
        max_episode_steps = gym.spec(env_id).max_episode_steps
    with open(steps_path, newline="") as f:  # a step logged twice (a resume): the later row
        by_step = {int(r["step"]): (int(r["plan_step"]), _expert(r)) for r in csv.DictReader(f)}
    logged = [(step, *by_step[step]) for step in sorted(by_step)]
    episodes, cursor = [], 0
    with open(train, newline="") as f:
        for row in csv.DictReader(f):
            end, length = int(row["step"]), int(row["length"])
            start = end - length  # num_timesteps before the episode's first step
            while cursor < len(logged) and logged[cursor][0] < start:
                cursor += 1
            phases: list[tuple[int, str, int]] = []
            while cursor < len(logged) and logged[cursor][0] < end:
                step, plan_step, expert = logged[cursor]
                if not phases or phases[-1][0] != plan_step:
                    phases.append((plan_step, expert, step - start))
                cursor += 1
            episodes.append(
                Episode(
                    index=int(row["episode"]),
                    end_step=end,
                    ret=float(row["return"]),
                    length=length,
                    fell=length < max_episode_steps,
                    phases=tuple(phases),
                )
            )
    return episodes


def falls_by_window(episodes: list[Episode], window: int) -> list[tuple[int, int, int]]:
    """(window start, falls, episodes) per `window` env steps, by the step each episode ended
    at (an episode ending exactly at 5000 belongs to 0–5k): whether falls grow as training goes."""
    counts: dict[int, list[int]] = {}
    for e in episodes:
        start = (e.end_step - 1) // window * window
        count = counts.setdefault(start, [0, 0])
        count[0] += e.fell
        count[1] += 1
    return [(start, falls, n) for start, (falls, n) in sorted(counts.items())]


def format_report(episodes: list[Episode], window: int = 5000) -> str:
    """A markdown table of the episodes, then the falls and the survivors by final plan step,
    then the falls per `window` env steps."""
    lines = [
        "| episode | ended at step | return | length | fell | plan steps (expert @ episode step) |",
        "|---|---|---|---|---|---|",
    ]
    for e in episodes:
        phases = " → ".join(f"{s}:{x} @{t}" for s, x, t in e.phases) or "—"
        fell = "yes" if e.fell else "no"
        lines.append(f"| {e.index} | {e.end_step} | {e.ret:.1f} | {e.length} | {fell} | {phases} |")
    falls = Counter(e.last_phase for e in episodes if e.fell)
    kept = [e for e in episodes if not e.fell]
    lines.append("")
    lines.append(
        f"{len(episodes)} episode(s): {sum(falls.values())} fell, {len(kept)} ran to the limit."
    )
    if falls:
        where = ", ".join(f"{phase}: {n}" for phase, n in sorted(falls.items()))
        lines.append(f"Falls by the plan step they happened in: {where}.")
    if kept:
        last = Counter(e.last_phase for e in kept)
        where = ", ".join(f"{phase}: {n}" for phase, n in sorted(last.items()))
        mean = sum(e.ret for e in kept) / len(kept)
        lines.append(f"Time-limit episodes by final plan step: {where} (mean return {mean:.1f}).")
    if episodes:
        where = ", ".join(
            f"{steps_text(start)}–{steps_text(start + window)}: {falls} of {n}"
            for start, falls, n in falls_by_window(episodes, window)
        )
        lines.append(f"Falls per {steps_text(window)} env steps: {where}.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a MetaWorld job folder (train.csv, steps.csv)")
    parser.add_argument(
        "--from-step", type=int, default=0, help="only episodes that end after this env step"
    )
    parser.add_argument("--max-episode-steps", type=int, help="default: the env's time limit")
    parser.add_argument(
        "--window", type=int, default=5000, help="env steps per window of the falls' count"
    )
    args = parser.parse_args(argv)
    if args.from_step < 0 or (args.max_episode_steps is not None and args.max_episode_steps < 1):
        parser.error("--from-step must be >= 0 and --max-episode-steps >= 1")
    if args.window < 1:
        parser.error("--window must be >= 1")
    try:
        episodes = read_episodes(args.folder, args.max_episode_steps)
    except (FileNotFoundError, KeyError, ValueError) as error:
        parser.error(str(error))
    print(format_report([e for e in episodes if e.end_step > args.from_step], args.window))


if __name__ == "__main__":
    main()
