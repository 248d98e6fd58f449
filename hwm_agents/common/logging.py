"""Per-run CSV logs (one row per episode or evaluation) and a progress bar for `learn()`."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any


class CSVLogger:
    """Appends rows to `path`; the header is the first row's keys (later new keys are refused,
    so columns never shift). Reopening an existing file appends, for resumed runs."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fields: list[str] | None = None
        if self.path.is_file() and self.path.stat().st_size:
            with open(self.path, newline="") as f:
                self.fields = next(csv.reader(f), None)

    def log(self, row: Mapping[str, Any]) -> None:
        if self.fields is None:
            self.fields = list(row)
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerow(self.fields)
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, self.fields).writerow(_formatted(self.path, self.fields, row))


def _formatted(path: Path, fields: list[str], row: Mapping[str, Any]) -> dict[str, Any]:
    """`row` as CSV log `path` (header `fields`) writes it; a column outside the header is an
    error rather than a silently misaligned file."""
    unknown = set(row) - set(fields)
    if unknown:
        raise ValueError(f"{path}: columns {sorted(unknown)} are not in its header")
    return {k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()}


class Progress:
    """A tqdm bar over env steps when `enabled`, else nothing (tqdm is imported lazily)."""

    def __init__(self, total: int, initial: int, enabled: bool, desc: str) -> None:
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total,
                initial=initial,
                desc=desc,
                unit="step",
                dynamic_ncols=True,
                smoothing=0.05,
            )

    def update(self, steps: int = 1, **postfix: float) -> None:
        if self.bar is not None:
            self.bar.update(steps)
            if postfix:
                self.bar.set_postfix({k: f"{v:.3g}" for k, v in postfix.items()}, refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def last_row(path: str | Path) -> dict[str, str] | None:
    """The last row of CSV log `path` as {column: text}, or None when it has no rows."""
    path = Path(path)
    if not path.is_file():
        return None
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return rows[-1] if rows else None


def replace_last_row(path: str | Path, row: Mapping[str, Any]) -> dict[str, str]:
    """Replace the last row of CSV log `path` by `row` in one atomic write (a crash leaves the
    old file or the new one, never a file without either row); returns the row replaced."""
    from hwm_agents.common.checkpoint import atomic_write_text

    path = Path(path)
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        rows, fields = list(reader), list(reader.fieldnames or [])
    if not rows:
        raise ValueError(f"{path} has no row to replace")
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fields)
    writer.writeheader()
    writer.writerows([*rows[:-1], _formatted(path, fields, row)])
    atomic_write_text(path, buffer.getvalue())
    return rows[-1]


def truncate_log(path: str | Path, max_step: int, key: str = "step") -> int:
    """Drop the rows of CSV log `path` past `max_step` (written after the checkpoint a run
    resumes from, so they would be logged twice); returns how many were dropped."""
    path = Path(path)
    if not path.is_file():
        return 0
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return 0
    column = rows[0].index(key)
    kept = [rows[0]] + [r for r in rows[1:] if int(float(r[column])) <= max_step]
    dropped = len(rows) - len(kept)
    if dropped:
        from hwm_agents.common.checkpoint import atomic_write_text

        buffer = io.StringIO()
        csv.writer(buffer).writerows(kept)
        atomic_write_text(path, buffer.getvalue())
    return dropped
