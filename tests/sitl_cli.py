"""``sitl run`` as a user runs it, for the end-to-end tests: a subprocess of ``python -m
harness.cli run SCENARIO --out DIR --no-progress ...`` (so a test and the command line give the
same verdict)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def sitl_run(
    scenario: Path, out: Path, *flags: str, timeout: float, cwd: Path
) -> subprocess.CompletedProcess[str]:
    """Run ``sitl run`` to completion; ``flags`` are appended after ``--no-progress``."""
    return subprocess.run(
        [sys.executable, "-m", "harness.cli", "run", str(scenario), "--out", str(out),
         "--no-progress", *flags],
        capture_output=True, text=True, timeout=timeout, cwd=cwd,
    )  # fmt: skip
