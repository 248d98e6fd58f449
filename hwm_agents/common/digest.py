"""File digests and the error for a file that does not match its record, without torch: the
expert library's cards are verified where planning runs on a fresh install (no torch imported).
`hwm_agents.common.checkpoint` re-exports both."""

from __future__ import annotations

import hashlib
import os


class CheckpointError(ValueError):
    """A checkpoint that is missing, malformed or does not match its recorded digest."""


def sha256_file(path: str | os.PathLike[str]) -> str:
    """The file's sha256 (hex), read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
