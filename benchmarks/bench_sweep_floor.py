"""The study against its physics floor, measured side by side in one run (issue 21, item 2).

    python benchmarks/bench_sweep_floor.py [--scenario scenarios/hover_bootstrap.toml]
                                           [--runs 10] [--workers 2] [--seed0 0]
                                           [--out /tmp/bench_sweep_floor] [--two-process]

1. floor: raw JSBSim, the shipped F450 (``FGFDMExec.run()`` at 360 Hz, no Python per step),
   for the sweep's whole simulated time (runs x the scenario's duration) split over the same
   number of worker processes, each pinned to its own CPU as a sweep worker is: the wall time
   of the physics alone, the least a study of that many runs can take here.
2. sweep: ``sitl sweep``'s ``run_sweep`` of the same runs (in-process by default, as
   ``sitl sweep``; ``--two-process`` for the old path): its wall time (runs only, no figures or
   report) and how many passed.
3. floor again, after the sweep (the VM's speed drifts): the ratio is taken to their mean.

Prints one JSON document: both floors, the sweep's wall time, wall per run, passes, the ratio
sweep / floor, and, for context, our own aircraft's raw speed (smp_quad, which the runs fly).

The VM's speed drifts by 2x within minutes when other work runs, so the two ways of running a
seed are also compared side by side:

    python benchmarks/bench_sweep_floor.py --compare-execution [--seeds 1,2]

runs each seed in-process on CPU 0 and as two processes on CPU 1 (both of its processes there,
as a pinned sweep worker runs them) at the same time, then with the CPUs swapped, and prints
each run, the mean wall per run of each way, the ratio in-process / two-process and whether
the two ways wrote the same truth.csv and controller.csv bytes.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

PHYSICS_HZ = 360.0


def raw_f450_fdm():
    """JSBSim's shipped F450 at 360 Hz on its hover command, its C++ stdout chatter silenced
    (the banner and files' version warnings are not ours); shared with bench_env.py."""
    import jsbsim

    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
        fdm.set_debug_level(0)
        fdm.load_model("F450")
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
    fdm.set_dt(1.0 / PHYSICS_HZ)
    fdm["fcs/throttle-cmd-norm"] = 0.415  # its hover command
    fdm.run_ic()
    return fdm


def _physics_worker(model: str, steps: int, cpu: int | None, barrier, results) -> None:
    """Load ``model``, wait for the others, then ``steps`` bare run() calls (a floor worker)."""
    if cpu is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {cpu})
    if model == "F450":
        fdm = raw_f450_fdm()
    else:
        from harness.dynamics.fdm import FdmConfig, QuadrotorFdm
        from harness.dynamics.state import InnerLoopCommand

        q = QuadrotorFdm(FdmConfig(aircraft=model, physics_hz=PHYSICS_HZ))
        q.command(InnerLoopCommand(thrust_norm=0.62))
        fdm = q.jsbsim_exec
    run = fdm.run
    barrier.wait()
    t0 = time.perf_counter()
    for _ in range(steps):
        run()
    results.put(time.perf_counter() - t0)


def physics_floor(model: str, sim_s_total: float, workers: int) -> float:
    """Wall time of ``sim_s_total`` seconds of ``model`` physics split over ``workers``
    processes that start together, each on its own CPU (as pinned sweep workers)."""
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    steps = round(sim_s_total * PHYSICS_HZ / workers)
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    barrier, results = ctx.Barrier(workers + 1), ctx.Queue()
    procs = [
        ctx.Process(
            target=_physics_worker,
            args=(model, steps, cpus[i] if len(cpus) >= workers else None, barrier, results),
        )
        for i in range(workers)
    ]
    for pr in procs:
        pr.start()
    barrier.wait()  # every worker has loaded its model
    t0 = time.perf_counter()
    for _ in procs:
        results.get()
    wall = time.perf_counter() - t0
    for pr in procs:
        pr.join()
    return wall


def one_run(how: str, cpu: int, scenario: str, seed: int, out: str) -> dict:
    """One seed through ``run_seed`` pinned to ``cpu``: in-process or as two processes."""
    os.sched_setaffinity(0, {cpu})
    from harness.runner.command_lines import VehicleOptions
    from harness.study.runner import run_seed

    t0 = time.perf_counter()
    res = run_seed(
        scenario, seed, out, vehicle_options=VehicleOptions(0.0, tlog=False),
        fork=how == "two-process", in_process=how == "in-process",
    )  # fmt: skip
    return {"how": how, "cpu": cpu, "seed": seed, "wall_s": time.perf_counter() - t0,
            "passed": res["passed"], "out": f"{out}/seed-{seed:04d}"}  # fmt: skip


def _one_run_proc(how: str, cpu: int, scenario: str, seed: int, tmp: str):
    import subprocess

    argv = [sys.executable, __file__, "--one-run", how, str(cpu), scenario, str(seed),
            f"{tmp}/{how}{cpu}"]  # fmt: skip
    return subprocess.Popen(argv, stdout=subprocess.PIPE, text=True)


def compare_execution(scenario: str, seeds: list[int]) -> dict:
    """Each seed both ways at once on CPUs 0 and 1, then swapped (see the module docstring)."""
    import tempfile

    if len(os.sched_getaffinity(0)) < 2:
        raise SystemExit("bench_sweep_floor: a side-by-side comparison needs two CPUs")
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench_sweep_floor_") as tmp:
        for seed in seeds:
            for order in (("in-process", "two-process"), ("two-process", "in-process")):
                procs = [
                    _one_run_proc(how, cpu, scenario, seed, tmp) for cpu, how in enumerate(order)
                ]
                pair = [json.loads(pr.communicate()[0].strip().splitlines()[-1]) for pr in procs]
                a_dir, b_dir = Path(pair[0]["out"]), Path(pair[1]["out"])
                same = all(
                    (a_dir / f).read_bytes() == (b_dir / f).read_bytes()
                    for f in ("truth.csv", "controller.csv")
                )
                for r in pair:
                    r["same_bytes"] = same
                runs += pair
    mean = {h: sum(r["wall_s"] for r in runs if r["how"] == h) / (2 * len(seeds))
            for h in ("in-process", "two-process")}  # fmt: skip
    return {
        "scenario": scenario, "seeds": seeds, "runs": runs, "mean_wall_per_run_s": mean,
        "ratio_in_to_two_process": mean["in-process"] / mean["two-process"],
        "same_bytes": all(r["same_bytes"] for r in runs),
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    if argv is None and sys.argv[1:2] == ["--one-run"]:
        how, cpu, scenario, seed, out = sys.argv[2:7]
        print(json.dumps(one_run(how, int(cpu), scenario, int(seed), out)))
        return 0
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=Path("scenarios/hover_bootstrap.toml"))
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed0", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("/tmp/bench_sweep_floor"))
    p.add_argument("--two-process", action="store_true", help="sweep as two processes a run")
    p.add_argument(
        "--compare-execution", action="store_true", help="in-process vs two-process side by side"
    )
    p.add_argument("--seeds", default="1,2", help="with --compare-execution")
    a = p.parse_args(argv)
    if a.compare_execution:
        seeds = [int(x) for x in a.seeds.split(",")]
        print(json.dumps(compare_execution(str(a.scenario), seeds), indent=1))
        return 0

    from harness.scenario import load_scenario
    from harness.study.cli import run_sweep

    duration = load_scenario(a.scenario).duration_s
    sim_total = a.runs * duration
    floor_before = physics_floor("F450", sim_total, a.workers)
    ours_before = physics_floor("smp_quad", sim_total, a.workers)
    seeds = list(range(a.seed0, a.seed0 + a.runs))
    results, sweep_wall = run_sweep(
        a.scenario, seeds, a.out, workers=a.workers, progress=False, force=True,
        in_process=not a.two_process,
    )  # fmt: skip
    floor_after = physics_floor("F450", sim_total, a.workers)
    floor = (floor_before + floor_after) / 2.0
    passed = sum(bool(r["passed"]) for r in results)
    report = {
        "scenario": str(a.scenario),
        "runs": a.runs,
        "workers": a.workers,
        "execution": "two-process" if a.two_process else "in-process",
        "sim_time_s_total": sim_total,
        "floor_f450_s": {"before": floor_before, "after": floor_after, "mean": floor},
        "smp_quad_raw_s": ours_before,
        "sweep_wall_s": sweep_wall,
        "wall_per_run_s": sorted(r["wall_time_s"] for r in results if r.get("wall_time_s")),
        "passed": passed,
        "ratio_sweep_to_floor": sweep_wall / floor,
        "ratio_smp_quad_to_f450": ours_before / floor_before,
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
    }
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
