"""``sitl run`` as a user runs it, for the end-to-end tests: a subprocess of ``python -m
harness.cli run SCENARIO --out DIR --no-progress ...`` (so a test and the command line give the
same verdict), and the arguments of the same command for tests that call
``harness.runner.cli.run_command`` in process (to hook into the run)."""

from __future__ import annotations

import argparse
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


def run_args(scenario: Path, out: Path, **overrides) -> argparse.Namespace:
    """The parsed arguments of ``sitl run SCENARIO --out OUT --no-progress`` (plots on, no
    seed or timeout override), with ``overrides`` (e.g. ``no_plots=True``, ``seed=5``)."""
    args = dict(
        scenario=scenario, out=out, seed=None, no_plots=False, timeout=None, no_progress=True
    )
    args.update(overrides)
    return argparse.Namespace(**args)
