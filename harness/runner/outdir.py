"""Output directories of ``sitl run`` and ``sitl sweep``: a user's files are never lost.

An explicit ``--out DIR`` that already holds files (an earlier run, or anything else) is refused
unless ``--force`` says to write over it; nothing on disk is touched before that decision. A
default name (``runs/NAME-YYYYmmdd-HHMMSS``) is claimed by creating it, so two runs started in
the same second, side by side or in two shells, never get the same directory.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path


class OutDirInUseError(Exception):
    """``--out`` holds files and ``--force`` was not given; the message says what to do."""


def claim_new_dir(root: Path, name: str) -> Path:
    """``root/NAME-YYYYmmdd-HHMMSS`` (``-1``, ``-2``, ... when taken), created here.

    ``mkdir`` without ``exist_ok`` is the claim: a name another process created a moment
    earlier raises ``FileExistsError`` and the next suffix is tried, so a check-then-create race
    cannot hand one directory to two runs.
    """
    root.mkdir(parents=True, exist_ok=True)
    base = root / f"{name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    out, n = base, 1
    while True:
        try:
            out.mkdir()
            return out
        except FileExistsError:
            out = base.with_name(f"{base.name}-{n}")
            n += 1


def entries(out: Path) -> list[str]:
    """The names in ``out``, sorted (``[]`` when it does not exist or is empty)."""
    if not out.is_dir():
        return []
    return sorted(p.name for p in out.iterdir())


def check_free(out: Path, force: bool, what: str = "run", hint: str = "") -> list[str]:
    """Raise :class:`OutDirInUseError` if ``out`` holds files and not ``force``; else return them.

    ``what`` names the thing that would be written (``run``, ``sweep``); ``hint`` adds a
    command-specific alternative to the message (e.g. ``--rescan``).
    """
    found = entries(out)
    if found and not force:
        shown = ", ".join(found[:6]) + (f" and {len(found) - 6} more" if len(found) > 6 else "")
        raise OutDirInUseError(
            f"--out {out} already holds files ({shown}), e.g. of an earlier {what}; nothing "
            f"was changed. Choose a new directory, or pass --force to write this {what} over "
            f"it{hint}"
        )
    return found
