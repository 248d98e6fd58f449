"""Continue a training job from one of its checkpoints under changed settings: an ablation that
shares everything up to that step (weights, buffer, optimizers, logs) with the run it forks.

    python tools/fork_run.py zoo/results/reference/door/metaworld_anchored/door/seed0 \
        zoo/results/reference/door/forks/anchored_reference_critic_25k/door/seed0 \
        --checkpoint /tmp/anch25k/checkpoint --set critic_target=reference

The new folder gets the checkpoint with the changed config, the source's train/eval/steps logs
cut at the checkpoint's step, a result.json whose segments end there and whose overrides are the
source's with the changes, and `fork.json` (source folder, step, the source checkpoint's sha256,
the changes, this commit). Resume it as any job: `hwm-zoo train <agent> <env> --steps N --out
<new folder>`, with no `--set` (the folder's settings) or the source's and the changes.
Only keys the agent reads afresh at every step may change (`FORKABLE`): shapes, optimizer
settings and seeds stay the checkpoint's.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from pathlib import Path
from typing import Any

import gymnasium as gym

import hwm_envs  # noqa: F401
from hwm_agents.common.checkpoint import atomic_write_text, checkpoint_exists, read_meta
from hwm_agents.common.config import ConfigError, from_dict, parse_overrides, to_dict
from hwm_agents.common.logging import truncate_log
from hwm_agents.common.provenance import provenance
from hwm_agents.registry import agent_class
from hwm_zoo.train import LOGS, earlier_segments

FORKABLE = frozenset(
    {
        "guidance_coef",
        "mpc_ref_coef",
        "mpc_ref_scale",
        "mpc_ref_radius",
        "critic_target",
        "plan_pessimism",
    }
)


def fork(
    source: Path, target: Path, changes: dict[str, Any], checkpoint: Path | None = None
) -> dict[str, Any]:
    """Write the fork into `target` (which must not hold a job) and return its fork.json."""
    record_path = source / "result.json"
    if not record_path.is_file():
        raise FileNotFoundError(f"{source} holds no result.json: not a training job's folder")
    if not changes:
        raise ValueError("nothing to change: give at least one --set key=value")
    refused = sorted(set(changes) - FORKABLE)
    if refused:
        raise ValueError(f"cannot fork with {refused} changed; forkable: {sorted(FORKABLE)}")
    if target.exists() and not target.is_dir():
        raise NotADirectoryError(f"{target} is a file, not a folder for the fork")
    if target.exists() and any(target.iterdir()):
        raise FileExistsError(f"{target} is not empty: a fork never overwrites a job")
    ckpt = checkpoint if checkpoint is not None else source / "checkpoint"
    if not checkpoint_exists(ckpt):
        raise FileNotFoundError(f"no checkpoint at {ckpt}")
    record = json.loads(record_path.read_text())
    missing = sorted({"agent", "env_id", "config"} - set(record))
    if missing:
        raise ValueError(f"{record_path} lacks {missing}: not a training job's record")
    env = gym.make(record["env_id"])
    cls = agent_class(record["agent"])
    agent = cls.load(ckpt, env)  # checks the sha256
    if to_dict(agent.config) != to_dict(from_dict(type(agent.config), record["config"])):
        raise ValueError(f"{ckpt} was not written by the job in {source}: their configs differ")
    step = agent.num_timesteps
    config = from_dict(type(agent.config), {**to_dict(agent.config), **changes})
    resolved = from_dict(type(agent.cfg), {**to_dict(agent.cfg), **changes})
    agent.config, agent.cfg = config, resolved

    target.mkdir(parents=True, exist_ok=True)
    agent.save(target / "checkpoint")
    reloaded = cls.load(target / "checkpoint", env)
    if to_dict(reloaded.config) != to_dict(config):
        raise RuntimeError("the forked checkpoint does not reload with the changed config")
    for name, after_checkpoint in LOGS.items():
        if (source / name).is_file():
            shutil.copyfile(source / name, target / name)
            truncate_log(target / name, step - after_checkpoint)
    wall = 0.0
    if (target / "eval.csv").is_file():  # the wall time of the last evaluation before the fork
        with open(target / "eval.csv", newline="") as f:
            evaluations = list(csv.DictReader(f))
        wall = float(evaluations[-1]["wall_s"]) if evaluations else 0.0
    segments = earlier_segments(record, step)
    atomic_write_text(
        target / "result.json",
        json.dumps(
            {
                **record,
                "finished": False,
                "num_timesteps": step,
                "wall_s": wall,
                "config": to_dict(config),
                "overrides": {**record.get("overrides", {}), **changes},
                "segments": segments,
            },
            indent=1,
        )
        + "\n",
    )
    info = {
        "source": str(source),
        "source_checkpoint": str(ckpt),
        "source_sha256": read_meta(ckpt)["sha256"],
        "step": step,
        "changes": changes,
        "commit": provenance()["commit"],
    }
    atomic_write_text(target / "fork.json", json.dumps(info, indent=1) + "\n")
    return info


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="the job folder to fork")
    parser.add_argument("target", type=Path, help="the new job folder (absent or empty)")
    parser.add_argument(
        "--checkpoint", type=Path, help="an earlier checkpoint of the source job (default: its own)"
    )
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    try:
        info = fork(args.source, args.target, parse_overrides(args.set), args.checkpoint)
    except (ConfigError, ValueError, OSError) as error:  # OSError: missing, existing, not a folder
        parser.error(str(error))
    print(json.dumps(info, indent=1))


if __name__ == "__main__":
    main()
