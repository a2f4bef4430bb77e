"""Wall time of the hover-bootstrap study: a few seeds through ``sitl sweep``'s runner, projected
to the 100-run study.

    python benchmarks/bench_study.py [--scenario scenarios/hover_bootstrap.toml] [--runs 2]
                                     [--workers 2] [--out /tmp/bench_study]
                                     [--lockstep-spin auto|default|WALL_S] [--no-pin-cpus]
                                     [--tlog]

Prints wall time per run, the real-time factor, the sweep's wall time and the projection
``100 / workers x wall per run`` (which assumes the machine is otherwise idle).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from harness.study.cli import run_sweep


def main(argv: list[str] | None = None) -> int:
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
    a = p.parse_args(argv)
    seeds = list(range(a.seed0, a.seed0 + a.runs))
    spin = {"auto": "auto", "default": None}.get(a.lockstep_spin)
    if spin is None and a.lockstep_spin != "default":
        spin = float(a.lockstep_spin)
    results, wall = run_sweep(
        a.scenario, seeds, a.out, workers=a.workers, progress=False, lockstep_spin_wall_s=spin,
        pin_cpus=not a.no_pin_cpus, tlog=a.tlog,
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
