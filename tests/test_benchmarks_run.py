"""The lockstep benchmark still runs end to end (a short run; no timing is asserted here)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_bench_lockstep_runs_and_prints_its_ratios():
    r = subprocess.run(
        [sys.executable, "benchmarks/bench_lockstep.py", "--sim-seconds", "2", "--repeat", "1"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert "ratio lockstep / raw" in r.stdout and "ticks" in r.stdout


def test_bench_wakeup_runs():
    r = subprocess.run(
        [sys.executable, "benchmarks/bench_wakeup.py", "--round-trips", "50", "--repeat", "1"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    assert "any CPU" in r.stdout and "one CPU" in r.stdout
