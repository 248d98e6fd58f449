"""Stage the checkpoints of unfinished reference runs in git, verified, while the runs go on.

Checkpoints are git-ignored (they are large and change every few minutes), but a working
session ends and stops its background runs: committing the latest checkpoint of each unfinished
job lets the next session resume it instead of starting over. A running job may replace its
checkpoint at any moment (tensors first, then the JSON that vouches for them), so this copies
the pair aside, checks the copy's sha256 against the copy's record (retrying when a write came
in between), and writes exactly the verified bytes into the index (`git hash-object -w` +
`git update-index --cacheinfo`). The job's CSVs and result.json are staged with it. Nothing is
committed: review with `git status`, check `python tools/submission_size.py` (a stop's commits
must stay under the submission limits), then `git commit`.

Usage: python tools/snapshot_runs.py [ROOT ...]   (default: zoo/results/reference)
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hwm_agents.common.checkpoint import sha256_file

LOGS = ("eval.csv", "train.csv", "steps.csv", "result.json", "curve.png")
RETRIES = 20


def git(*args: str, stdin: bytes | None = None) -> str:
    return (
        subprocess.run(["git", *args], input=stdin, check=True, capture_output=True)
        .stdout.decode()
        .strip()
    )


def stage_blob(source: Path, path: Path) -> None:
    """Write `source`'s bytes into the index under `path` (ignored paths included)."""
    sha = git("hash-object", "-w", str(source))
    git("update-index", "--add", "--cacheinfo", f"100644,{sha},{path.as_posix()}")


def verified_copy(folder: Path, into: Path) -> tuple[Path, Path, int]:
    """Copy checkpoint.json and its tensor file into `into` until the pair matches."""
    for _ in range(RETRIES):
        record_copy = into / "checkpoint.json"
        shutil.copyfile(folder / "checkpoint.json", record_copy)
        record = json.loads(record_copy.read_text())
        tensor_copy = into / record["tensors"]
        shutil.copyfile(folder / record["tensors"], tensor_copy)
        if sha256_file(tensor_copy) == record["sha256"]:
            return record_copy, tensor_copy, int(record["meta"].get("num_timesteps", -1))
        time.sleep(3)  # a save came in between the two copies
    raise RuntimeError(f"{folder}: the checkpoint kept changing while it was copied")


def snapshot(folder: Path) -> str:
    result = folder / "result.json"
    if result.exists() and json.loads(result.read_text()).get("finished"):
        return "finished (its files are committed as they are)"
    with tempfile.TemporaryDirectory() as tmp:
        record, tensors, steps = verified_copy(folder, Path(tmp))
        stage_blob(tensors, folder / tensors.name)
        stage_blob(record, folder / "checkpoint.json")
    for name in LOGS:
        if (folder / name).exists():
            git("add", "-f", str(folder / name))
    return f"checkpoint at step {steps} staged"


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "roots", nargs="*", default=["zoo/results/reference"], help="folders to search for jobs"
    )
    roots = parser.parse_args(argv).roots
    missing = [root for root in roots if not Path(root).is_dir()]
    if missing:
        parser.error(f"not a folder: {' '.join(missing)}")
    folders = sorted({p.parent for root in roots for p in Path(root).rglob("checkpoint.json")})
    if not folders:
        print(f"no checkpoints under {' '.join(roots)}")
        return 1
    for folder in folders:
        print(f"{folder}: {snapshot(folder)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
