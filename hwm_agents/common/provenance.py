"""Where a result came from: commit, command, hardware, package versions."""

from __future__ import annotations

import platform
import subprocess
import sys
from functools import lru_cache
from importlib import metadata
from pathlib import Path

PACKAGES = ("hwm", "torch", "numpy", "mujoco", "gymnasium", "stable-baselines3", "safetensors")


RESULTS = ":(exclude)zoo/results"
"""A git pathspec: the committed results, left out of the `-dirty` check."""


CHECKOUT = Path(__file__).resolve().parents[2]
"""The repository this package runs from (when it runs from a checkout)."""


@lru_cache(maxsize=4)
def git_commit(root: Path = CHECKOUT) -> str:
    """The commit of the checkout at `root` (this package's by default), with `-dirty` if it has
    uncommitted changes, or `unknown`.

    Changes under `RESULTS` do not count: running jobs rewrite their own folders there, and a
    result file is not code."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", RESULTS],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("-dirty" if dirty.strip() else "")


@lru_cache(maxsize=1)
def hardware() -> dict[str, object]:
    """CPU model and count, whether it has bf16 matmul units, memory, and the CUDA device if
    torch sees one."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    from hwm_agents.common.device import cpu_has_native_bf16

    info: dict[str, object] = {
        "cpu": cpu,
        "cpu_count": _cpu_count(),
        "platform": platform.platform(),
        "bf16_native": cpu_has_native_bf16(),
    }
    try:
        pages = Path("/proc/meminfo").read_text().split()
        info["memory_gib"] = round(int(pages[1]) / 2**20, 1)
    except (OSError, IndexError, ValueError):
        pass
    try:
        import torch

        if torch.cuda.is_available():
            info["cuda"] = torch.cuda.get_device_name(0)
    except ImportError:
        pass
    return info


def _cpu_count() -> int:
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def package_versions(names: tuple[str, ...] = PACKAGES) -> dict[str, str]:
    versions = {"python": sys.version.split()[0]}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def command_line() -> str:
    return " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])


def provenance() -> dict[str, object]:
    return {
        "commit": git_commit(),
        "command": command_line(),
        "hardware": hardware(),
        "packages": package_versions(),
    }
