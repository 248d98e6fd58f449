"""Checkpoints: safetensors for tensors, JSON for everything else, sha256-checked, atomic.

A checkpoint `name` is two files, `name.safetensors` and `name.json`. The JSON records the
sha256 of the tensor file, so loading a file that was truncated, swapped or edited is refused
before any tensor is read, and nothing is ever unpickled. Writes go to temporary files that are
renamed into place (tensors first, then the JSON that vouches for them), so a run killed
mid-save leaves the previous checkpoint loadable.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from hwm_agents.common.digest import CheckpointError, sha256_file  # re-exported

FORMAT = "hwm-checkpoint/1"
_HEX = "0123456789abcdef"  # sha256_file's hexdigest


class RunLockedError(RuntimeError):
    """Another process holds the run folder: two writers would corrupt its checkpoints."""


@contextlib.contextmanager
def run_lock(folder: str | os.PathLike[str]) -> Iterator[None]:
    """Hold an exclusive lock on `folder` (its `.lock` file) while a job writes there."""
    import fcntl

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunLockedError(f"{folder} is in use by another running job") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@contextlib.contextmanager
def restoring(path: str | os.PathLike[str]) -> Iterator[None]:
    """Loading state into an agent rebuilt from the checkpoint at `path`: a state that does not
    fit it (shapes or keys of a config edited by hand, say; the tensors' digest still holds)
    becomes a CheckpointError naming the file instead of torch's traceback."""
    try:
        yield
    except CheckpointError:  # already says what is wrong
        raise
    except (RuntimeError, KeyError, ValueError) as err:
        raise CheckpointError(f"{path} does not fit its own config: {err}") from None


def run_locked(folder: str | os.PathLike[str]) -> bool:
    """Whether a live process holds `folder`'s run lock (a job is running there now); reads
    only, and a lock left by a killed process does not count."""
    import fcntl

    path = Path(folder) / ".lock"
    if not path.is_file():
        return False
    with open(path) as handle:  # "r": never creates nor truncates the file
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(handle, fcntl.LOCK_UN)
        return False


def _paths(path: str | os.PathLike[str]) -> tuple[Path, Path]:
    base = Path(path)
    if base.suffix in (".safetensors", ".json"):
        base = base.with_suffix("")
    return base.with_name(base.name + ".safetensors"), base.with_name(base.name + ".json")


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write `text` to `path` through a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; checkpoints are shared files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_checkpoint(
    path: str | os.PathLike[str],
    tensors: Mapping[str, torch.Tensor | np.ndarray],
    meta: Mapping[str, Any],
) -> Path:
    """Write `tensors` and the JSON-serializable `meta` as checkpoint `path`; returns the JSON path.

    Numpy arrays are stored as tensors of the same dtype; tensors are moved to the CPU and made
    contiguous (safetensors refuses shared or strided storage).
    """
    tensor_path, json_path = _paths(path)
    tensor_path.parent.mkdir(parents=True, exist_ok=True)
    flat: dict[str, torch.Tensor] = {}
    for key, value in tensors.items():
        tensor = (
            torch.from_numpy(np.ascontiguousarray(value))
            if isinstance(value, np.ndarray)
            else value
        )
        if not isinstance(tensor, torch.Tensor):
            raise TypeError(f"checkpoint entry {key!r} is {type(value).__name__}, not a tensor")
        flat[key] = tensor.detach().to("cpu").contiguous().clone()
    fd, tmp = tempfile.mkstemp(dir=tensor_path.parent, prefix=f".{tensor_path.name}.")
    os.close(fd)
    try:
        save_file(flat, tmp)
        os.chmod(tmp, 0o644)
        digest = sha256_file(tmp)
        os.replace(tmp, tensor_path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    record = {"format": FORMAT, "tensors": tensor_path.name, "sha256": digest, "meta": dict(meta)}
    atomic_write_text(json_path, json.dumps(record, indent=1, sort_keys=True) + "\n")
    return json_path


def read_meta(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The checkpoint's JSON record (format, tensor file name, sha256, meta), validated."""
    _, json_path = _paths(path)
    if not json_path.is_file():
        raise CheckpointError(f"no checkpoint at {json_path}")
    try:
        record = json.loads(json_path.read_text())
    except json.JSONDecodeError as err:
        raise CheckpointError(f"{json_path} is not valid JSON: {err}") from None
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        raise CheckpointError(f"{json_path} is not an {FORMAT} checkpoint")
    for key in ("tensors", "sha256", "meta"):
        if key not in record:
            raise CheckpointError(f"{json_path} lacks {key!r}")
    tensors, digest, meta = record["tensors"], record["sha256"], record["meta"]
    if not (isinstance(tensors, str) and tensors and Path(tensors).name == tensors):
        raise CheckpointError(f"{json_path}: 'tensors' must be a file name, got {tensors!r}")
    if not (isinstance(digest, str) and len(digest) == 64 and set(digest) <= set(_HEX)):
        raise CheckpointError(f"{json_path}: 'sha256' must be 64 hex digits, got {digest!r}")
    if not isinstance(meta, dict):
        raise CheckpointError(f"{json_path}: 'meta' must be a JSON object, got {meta!r}")
    # the step counter every training checkpoint records (agents, expert runs) and resumes from
    steps = meta.get("num_timesteps", 0)
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise CheckpointError(
            f"{json_path}: 'num_timesteps' must be a non-negative integer, got {steps!r}"
        )
    return record


def load_checkpoint(
    path: str | os.PathLike[str], device: str | torch.device = "cpu"
) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Load checkpoint `path` → (tensors, meta), refusing a tensor file whose sha256 differs."""
    tensor_path, json_path = _paths(path)
    record = read_meta(path)
    tensor_path = json_path.with_name(record["tensors"])
    if not tensor_path.is_file():
        raise CheckpointError(f"{json_path} refers to {tensor_path}, which is missing")
    actual = sha256_file(tensor_path)
    if actual != record["sha256"]:
        raise CheckpointError(
            f"{tensor_path} has sha256 {actual[:16]}…, but {json_path.name} records "
            f"{record['sha256'][:16]}…: the file was modified or belongs to another checkpoint"
        )
    return load_file(str(tensor_path), device=str(device)), record["meta"]


def checkpoint_exists(path: str | os.PathLike[str]) -> bool:
    tensor_path, json_path = _paths(path)
    return tensor_path.is_file() and json_path.is_file()


def optimizer_state(prefix: str, optimizer: torch.optim.Optimizer) -> tuple[dict, dict]:
    """Split an optimizer's state_dict into flat tensors (`prefix/<param>/<key>`) and JSON."""
    state = optimizer.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for param_id, entries in state["state"].items():
        for key, value in entries.items():
            if isinstance(value, torch.Tensor):
                tensors[f"{prefix}/{param_id}/{key}"] = value
            else:
                scalars.setdefault(str(param_id), {})[key] = value
    return tensors, {"param_groups": state["param_groups"], "scalars": scalars}


def load_optimizer_state(
    prefix: str, optimizer: torch.optim.Optimizer, tensors: Mapping[str, torch.Tensor], meta: dict
) -> None:
    """Inverse of `optimizer_state`: restore `optimizer` from its flat tensors and JSON."""
    state: dict[int, dict[str, Any]] = {}
    lead = prefix + "/"
    for name, value in tensors.items():
        if name.startswith(lead):
            param_id, key = name[len(lead) :].split("/", 1)
            state.setdefault(int(param_id), {})[key] = value
    for param_id, entries in meta.get("scalars", {}).items():
        state.setdefault(int(param_id), {}).update(entries)
    optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
