"""Which job a folder's run is: one agent on one env with one seed and one set of settings.

`hwm-zoo train` and the leaderboard both refuse a folder whose `result.json` records another
job: resuming it, or skipping it as finished, would mix two runs' logs or report the wrong run.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

RUNTIME_KEYS = ("threads", "device")  # may differ between the runs of one job folder


class JobRecordError(ValueError):
    """A `result.json` that is not a job record (truncated, edited, another file's)."""


def read_job_record(path: str | Path) -> dict[str, Any] | None:
    """The job record at `path` (a job folder's `result.json`), or None when there is none.

    A corrupt one is refused with an error naming the file: skipping, resuming or tabulating
    the job on a guess would report or extend the wrong run.
    """
    path = Path(path)
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise JobRecordError(f"{path}: not a job record: invalid JSON ({err})") from None
    if not isinstance(record, dict):
        raise JobRecordError(
            f"{path}: not a job record: a JSON {type(record).__name__}, not an object"
        )
    if not isinstance(record.get("overrides", {}), dict):
        raise JobRecordError(
            f"{path}: not a job record: 'overrides' is {record['overrides']!r}, not an object"
        )
    return record


def comparable(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Overrides as JSON would store them, without the runtime keys that may change."""
    plain = json.loads(json.dumps(dict(overrides), sort_keys=True))
    return {k: v for k, v in plain.items() if k not in RUNTIME_KEYS}


def job_mismatch(
    record: Mapping[str, Any],
    agent: str,
    env_id: str,
    seed: int,
    overrides: Mapping[str, Any],
) -> str | None:
    """How the run in `record` (a job's `result.json`) differs from the job described by the
    other arguments, or None when it is that job."""
    theirs = (record.get("agent"), record.get("env_id"), record.get("seed"))
    their_overrides = comparable(record.get("overrides", {}))
    if theirs == (agent, env_id, seed) and their_overrides == comparable(overrides):
        return None
    return (
        f"it holds a run of {theirs[0]} on {theirs[1]} (seed {theirs[2]}, overrides "
        f"{their_overrides}), not {agent} on {env_id} (seed {seed}, overrides "
        f"{comparable(overrides)})"
    )
