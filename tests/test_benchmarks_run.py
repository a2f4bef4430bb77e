"""The lockstep benchmark still runs end to end (a short run; no timing is asserted here)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from toml_text import tiny_smp_scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["benchmarks/bench_lockstep.py", "--sim-seconds", "2", "--repeat", "1"],
         ("ratio lockstep / raw", "ticks")),
        (["benchmarks/bench_wakeup.py", "--round-trips", "50", "--repeat", "1"],
         ("any CPU", "one CPU")),
        (["benchmarks/bench_env.py", "--sim-seconds", "2", "--repeat", "1"],
         ("ratio_env_to_raw", "raw_f450_sim_s_per_wall_s")),
    ],
)  # fmt: skip
def test_benchmark_runs_and_prints_its_figures(args, expected):
    r = subprocess.run(
        [sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert all(text in r.stdout for text in expected), r.stdout[-2000:]


TINY_SCENARIO = tiny_smp_scenario("bench_trees_tiny", 3.0, 1.0)


TWO_CPUS = pytest.mark.skipif(
    not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
    reason="bench_study's side-by-side comparisons pin their two workers to two CPUs",
)


def _bench_study(tmp_path, *args: str) -> dict:
    """``bench_study.py ARGS`` on the tiny scenario; its JSON report."""
    sc = tmp_path / "tiny.toml"
    sc.write_text(TINY_SCENARIO)
    r = subprocess.run(
        [sys.executable, "benchmarks/bench_study.py", *args, "--scenario", str(sc)],
        cwd=ROOT, capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


@TWO_CPUS
def test_bench_study_compares_two_trees_side_by_side(tmp_path):
    """This tree and a symlink to it: four pinned runs (each tree on each CPU once), the same
    results, a ratio of the same code near 1."""
    twin = tmp_path / "twin"
    twin.symlink_to(ROOT)
    doc = _bench_study(tmp_path, "--trees", ".", str(twin), "--seeds", "4")
    assert doc["same_results"] is True and len(doc["runs"]) == 4
    pairs = sorted((run["tree"] == str(twin), run["cpu"]) for run in doc["runs"])
    assert pairs == [(False, 0), (False, 1), (True, 0), (True, 1)]
    assert all(run["result"]["passed"] for run in doc["runs"])
    assert 0.2 < doc["ratio_to_first"] < 5.0


@TWO_CPUS
def test_bench_study_compares_forked_and_execd_runs(tmp_path):
    """Each way on each CPU once, two seeds each time: the same results both ways."""
    doc = _bench_study(tmp_path, "--compare-spawn", "--seeds", "4,5")
    assert doc["same_results"] is True and len(doc["runs"]) == 8
    assert sorted({(run["how"], run["cpu"]) for run in doc["runs"]}) == [
        ("exec", 0),
        ("exec", 1),
        ("fork", 0),
        ("fork", 1),
    ]
    assert all(run["result"]["passed"] for run in doc["runs"])
    assert 0.2 < doc["ratio_fork_to_exec"] < 5.0
