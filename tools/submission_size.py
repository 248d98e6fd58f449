"""How big this session's submission is, against the limits a stop must stay under.

A stop submits every commit since the landed main it started from, and is refused whole when
their diffs, added up as text, pass 256 MiB, or when they pack to more than 512 MiB. Binary
files count as git's `--binary` diff text (deflated, then base85), and a modified binary counts
twice: once forward and once in reverse (replacing a 28 MB checkpoint by a 33 MB one counted
49 MiB). Snapshot the runs once, at the end of a session, and check here before stopping. (A
whole session's work was refused for this once.)

    python tools/submission_size.py [BASE]   # BASE: default, the commit main was created from

It counts BASE..HEAD plus whatever is staged (the snapshot of `tools/snapshot_runs.py` before
its commit) and exits 1 when either total passes `--margin` (default 0.8) of its limit.
"""

from __future__ import annotations

import argparse
import subprocess
import sys

MIB = 1 << 20
DIFF_LIMIT, PACK_LIMIT = 256 * MIB, 512 * MIB


def git(*args: str, stdin: bytes | None = None) -> bytes:
    return subprocess.run(["git", *args], input=stdin, check=True, capture_output=True).stdout


def session_base() -> str:
    """The oldest entry of main's reflog: the landed commit this checkout was created from."""
    entries = git("reflog", "show", "--format=%H", "main").split()
    if not entries:
        raise SystemExit("main has no reflog: pass the landed commit as BASE")
    return entries[-1].decode()


def diff_bytes(*spec: str) -> int:
    """Bytes of `git diff --binary` text for `spec` (a commit range or `--cached`)."""
    return len(git("diff", "--binary", "--no-color", "--no-ext-diff", *spec))


def packed_bytes(base: str) -> int:
    """Bytes of the thin pack that would carry BASE..HEAD (what a push sends)."""
    revs = f"HEAD\n^{base}\n".encode()
    return len(git("pack-objects", "--revs", "--thin", "--stdout", "-q", stdin=revs))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", nargs="?", help="the landed commit (default: main's first)")
    parser.add_argument(
        "--margin", type=float, default=0.8, help="fail above this share of a limit"
    )
    args = parser.parse_args(argv)
    if not 0 < args.margin <= 1:
        parser.error(f"--margin must be in (0, 1], got {args.margin}")
    base = args.base or session_base()
    try:
        git("rev-parse", "--verify", f"{base}^{{commit}}")
    except subprocess.CalledProcessError:
        parser.error(f"{base!r} is not a commit")
    commits = git("rev-list", "--reverse", f"{base}..HEAD").decode().split()
    total = 0
    for commit in commits:
        size = diff_bytes(f"{commit}^!")
        total += size
        subject = git("log", "-1", "--format=%s", commit).decode().strip()[:70]
        print(f"{commit[:8]}  {size / MIB:8.2f} MiB  {subject}")
    staged = diff_bytes("--cached")
    if staged:
        print(f"{'staged':8}  {staged / MIB:8.2f} MiB  (not committed yet)")
    total += staged
    packed = packed_bytes(base)
    ok = total <= args.margin * DIFF_LIMIT and packed <= args.margin * PACK_LIMIT
    print(
        f"diff text {total / MIB:.1f} of {DIFF_LIMIT // MIB} MiB, packed {packed / MIB:.1f} of "
        f"{PACK_LIMIT // MIB} MiB (commits only) since {base[:8]}: "
        + ("fits" if ok else f"OVER {args.margin:.0%} of a limit")
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
