"""Wall time of the hover-bootstrap study: a few seeds through ``sitl sweep``'s runner, projected
to the 100-run study.

    python benchmarks/bench_study.py [--scenario scenarios/hover_bootstrap.toml] [--runs 2]
                                     [--workers 2] [--out /tmp/bench_study]
                                     [--lockstep-spin auto|default|WALL_S] [--no-pin-cpus]
                                     [--tlog] [--exec]

Prints wall time per run, the real-time factor, the sweep's wall time and the projection
``100 / workers x wall per run`` (which assumes the machine is otherwise idle).

The VM's speed swings by 10 % and more between hours, so a change is judged side by side:

    python benchmarks/bench_study.py --trees /path/to/baseline/checkout . [--seeds 0,1]

runs one seed of the scenario from each of two source trees at the same time, each pinned to
its own CPU as a sweep worker is (vehicle and ``fly`` on that CPU, no lockstep spin, no tlog
where the tree knows that option), then again with the CPUs swapped, for every seed. It prints
each run, each tree's mean wall time per run, the ratio to the first tree, and whether both
trees gave the same results (seed by seed: passed, test RMSE, take-off). Each run there is a
fresh process, so a tree that forks its runs (``sitl sweep``'s fork server) pays the server's
start-up in every run; compare the two ways of starting runs with

    python benchmarks/bench_study.py --compare-spawn [--seeds 1,2,3]

which runs the seeds one after the other in one worker that forks them from its fork server and
in one that execs them (as ``sitl sweep --exec``), both at once, each pinned to its own CPU,
then again with the CPUs swapped; it prints the runs, the mean wall per run of each way, the
ratio fork / exec and whether the results are the same.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULT_KEYS = ("passed", "test_rmse_m", "takeoff_time_s")


def _timed(run_seed, scenario: str, seed: int, out: str, **options) -> tuple[float, dict]:
    """Wall time of one ``run_seed`` and the results two ways of running it must agree on."""
    t0 = time.perf_counter()
    res = run_seed(scenario, seed, out, **options)
    return time.perf_counter() - t0, {k: res.get(k) for k in RESULT_KEYS}


def one_run(tree: str, cpu: int, scenario: str, seed: int, out: str) -> dict:
    """One ``run_seed`` of ``tree``'s code (imported from it), pinned to ``cpu``."""
    sys.path.insert(0, tree)
    os.sched_setaffinity(0, {cpu})
    from harness.study.runner import run_seed

    options: dict = {}
    params = inspect.signature(run_seed).parameters
    if "fork" in params:
        options["fork"] = True
    if "vehicle_options" in params:
        from harness.runner.launcher import VehicleOptions

        options["vehicle_options"] = VehicleOptions(lockstep_spin_wall_s=0.0, tlog=False)
    elif "lockstep_spin_wall_s" in params:
        options["lockstep_spin_wall_s"] = 0.0
    wall, result = _timed(run_seed, str(Path(tree) / scenario), seed, out, **options)
    return {"runs": [{"tree": tree, "cpu": cpu, "seed": seed, "wall_s": wall, "result": result}]}


def spawn_worker(how: str, cpu: int, scenario: str, seeds: list[int], out: str) -> dict:
    """The seeds one after the other in this process, pinned to ``cpu``, their processes forked
    from this process's fork server (``how == "fork"``) or exec'd."""
    os.sched_setaffinity(0, {cpu})
    from harness.runner.launcher import VehicleOptions
    from harness.study.runner import run_seed

    options = {"vehicle_options": VehicleOptions(0.0, tlog=False), "fork": how == "fork"}
    runs = []
    for seed in seeds:
        wall, result = _timed(run_seed, scenario, seed, out, **options)
        runs.append({"how": how, "cpu": cpu, "seed": seed, "wall_s": wall, "result": result})
    return {"runs": runs}


def _side_by_side(argv_pairs: list[list[list[str]]]) -> list[dict]:
    """Each pair of worker commands at once (each worker pins itself to its CPU); the runs they
    report on their last output line."""
    if len(os.sched_getaffinity(0)) < 2:
        raise SystemExit("bench_study: a side-by-side comparison needs two CPUs")
    runs = []
    for argvs in argv_pairs:
        procs = [subprocess.Popen(a, stdout=subprocess.PIPE, text=True) for a in argvs]
        for proc in procs:
            out, _ = proc.communicate()
            runs += json.loads(out.strip().splitlines()[-1])["runs"]
    return runs


def _compared(runs: list[dict], key: str, labels, seeds: list[int]) -> tuple[dict, bool]:
    """Mean wall per run of each label (every seed ran once on each CPU), and whether every
    seed gave the same results in all its runs."""
    mean = {x: sum(r["wall_s"] for r in runs if r[key] == x) / (2 * len(seeds)) for x in labels}
    same = all(len({json.dumps(r["result"]) for r in runs if r["seed"] == s}) == 1 for s in seeds)
    return mean, same


def compare_spawn(scenario: str, seeds: list[int]) -> dict:
    """Fork and exec workers at once on CPUs 0 and 1, then swapped (see the module docstring)."""
    with tempfile.TemporaryDirectory(prefix="bench_study_spawn_") as tmp:
        runs = _side_by_side([
            [[sys.executable, __file__, "--spawn-worker", how, str(cpu), scenario,
              ",".join(map(str, seeds)), f"{tmp}/{how}{cpu}"]
             for cpu, how in enumerate(order)]
            for order in (("fork", "exec"), ("exec", "fork"))
        ])  # fmt: skip
    mean, same = _compared(runs, "how", ("fork", "exec"), seeds)
    return {
        "scenario": scenario, "seeds": seeds, "runs": runs, "mean_wall_per_run_s": mean,
        "ratio_fork_to_exec": mean["fork"] / mean["exec"], "same_results": same,
    }  # fmt: skip


def compare_trees(trees: list[str], scenario: str, seeds: list[int]) -> dict:
    """Both trees at once on CPUs 0 and 1, then swapped, per seed (see the module docstring)."""
    if len(trees) != 2:
        raise SystemExit("bench_study --trees: needs exactly two trees")
    with tempfile.TemporaryDirectory(prefix="bench_study_trees_") as tmp:
        runs = _side_by_side([
            [[sys.executable, __file__, "--one-run", tree, str(cpu), scenario, str(seed),
              f"{tmp}/{cpu}"]
             for cpu, tree in enumerate(order)]
            for seed in seeds
            for order in (trees, trees[::-1])
        ])  # fmt: skip
    mean, same = _compared(runs, "tree", trees, seeds)
    return {
        "scenario": scenario, "seeds": seeds, "runs": runs, "mean_wall_per_run_s": mean,
        "ratio_to_first": mean[trees[1]] / mean[trees[0]], "same_results": same,
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    if argv is None and sys.argv[1:2] == ["--one-run"]:
        tree, cpu, scenario, seed, out = sys.argv[2:7]
        print(json.dumps(one_run(tree, int(cpu), scenario, int(seed), out)))
        return 0
    if argv is None and sys.argv[1:2] == ["--spawn-worker"]:
        how, cpu, scenario, seeds, out = sys.argv[2:7]
        seed_list = [int(x) for x in seeds.split(",")]
        print(json.dumps(spawn_worker(how, int(cpu), scenario, seed_list, out)))
        return 0
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=Path("scenarios/hover_bootstrap.toml"))
    p.add_argument("--runs", type=int, default=2)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed0", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("/tmp/bench_study"))
    p.add_argument(
        "--lockstep-spin",
        default="auto",
        metavar="auto|default|WALL_S",
        help="the vehicles' --lockstep-spin: auto (what `sitl sweep` does), default (the "
        "vehicle's 2 ms) or seconds",
    )
    p.add_argument(
        "--no-pin-cpus",
        action="store_true",
        help="workers not pinned to one CPU each (`sitl sweep --no-pin-cpus`), for an A/B",
    )
    p.add_argument(
        "--tlog", action="store_true", help="runs record vehicle.tlog (`sitl sweep --tlog`)"
    )
    p.add_argument(
        "--exec", action="store_true", dest="exec_runs", help="exec the runs (`sitl sweep --exec`)"
    )
    p.add_argument("--trees", nargs=2, metavar="TREE", help="compare two source trees")
    p.add_argument(
        "--compare-spawn", action="store_true", help="compare forked and exec'd runs side by side"
    )
    p.add_argument(
        "--seeds", default=None, help="with --trees (default 0,1) or --compare-spawn (1,2,3)"
    )
    a = p.parse_args(argv)
    if a.compare_spawn:
        seeds = [int(x) for x in (a.seeds or "1,2,3").split(",")]
        print(json.dumps(compare_spawn(str(a.scenario), seeds), indent=1))
        return 0
    if a.trees:
        trees = [os.path.abspath(t) for t in a.trees]  # a symlinked copy stays a tree of its own
        if trees[0] == trees[1]:
            p.error("--trees: give two different trees (a symlink to the same one will do)")
        seeds = [int(x) for x in (a.seeds or "0,1").split(",")]
        print(json.dumps(compare_trees(trees, str(a.scenario), seeds), indent=1))
        return 0
    from harness.study.cli import run_sweep

    seeds = list(range(a.seed0, a.seed0 + a.runs))
    spin = {"auto": "auto", "default": None}.get(a.lockstep_spin)
    if spin is None and a.lockstep_spin != "default":
        spin = float(a.lockstep_spin)
    results, wall = run_sweep(
        a.scenario, seeds, a.out, workers=a.workers, progress=False, lockstep_spin_wall_s=spin,
        pin_cpus=not a.no_pin_cpus, tlog=a.tlog, fork=not a.exec_runs,
    )  # fmt: skip
    per_run = [r["wall_time_s"] for r in results if r.get("wall_time_s")]
    sims = [r["sim_time_s"] for r in results if r.get("sim_time_s")]
    mean = sum(per_run) / len(per_run)
    report = {
        "scenario": str(a.scenario),
        "runs": len(results),
        "workers": a.workers,
        "lockstep_spin": a.lockstep_spin,
        "pin_cpus": not a.no_pin_cpus,
        "tlog": a.tlog,
        "fork": not a.exec_runs,
        "sweep_wall_s": wall,
        "wall_per_run_s": per_run,
        "realtime_factor": (sum(sims) / sum(per_run)) if sims else None,
        "projected_100_runs_s": 100 * mean / a.workers,
        "passed": [r["passed"] for r in results],
    }
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
