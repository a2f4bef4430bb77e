"""The lockstep benchmark still runs end to end (a short run; no timing is asserted here)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["benchmarks/bench_lockstep.py", "--sim-seconds", "2", "--repeat", "1"],
         ("ratio lockstep / raw", "ticks")),
        (["benchmarks/bench_wakeup.py", "--round-trips", "50", "--repeat", "1"],
         ("any CPU", "one CPU")),
    ],
)  # fmt: skip
def test_benchmark_runs_and_prints_its_figures(args, expected):
    r = subprocess.run(
        [sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert all(text in r.stdout for text in expected), r.stdout[-2000:]
