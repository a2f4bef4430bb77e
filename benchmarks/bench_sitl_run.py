"""Real-time factor of ``sitl run scenarios/pid_hover.toml`` beside raw JSBSim, in one run.

    python benchmarks/bench_sitl_run.py [--scenario scenarios/pid_hover.toml] [--repeat 3]
                                        [--raw-seconds 60] [--plots]

1. raw: bare ``FGFDMExec.run()`` of the scenario's aircraft at its physics rate, in this
   process: steps/s and the real-time factor that corresponds to (steps/s / physics_hz).
2. sitl run: the full scenario, both processes (``fly`` + ``sitl vehicle``), recording on
   (truth.csv, controller.csv, vehicle.tlog; plots only with ``--plots``): real-time factor of
   the whole run (sim time / wall time including process start-up and shutdown) and of the
   vehicle loop itself (what the vehicle reports on its last progress line).

Prints both and their ratio. The best of ``--repeat`` runs is reported (least disturbed).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_lockstep import raw_jsbsim  # benchmarks/ is sys.path[0] when run as a script

ROOT = Path(__file__).resolve().parents[1]


def sitl_run(scenario: Path, out: Path, plots: bool) -> dict:
    cmd = [sys.executable, "-m", "harness.cli", "run", str(scenario), "--out", str(out),
           "--no-progress"]  # fmt: skip
    if not plots:
        cmd.append("--no-plots")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    summary = (
        json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    )
    return {"exit": proc.returncode, "cli_wall_s": wall, "summary": summary, "stderr": proc.stderr}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "pid_hover.toml")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--raw-seconds", type=float, default=60.0, help="sim seconds of raw JSBSim")
    ap.add_argument("--plots", action="store_true", help="also write plots (post-processing)")
    args = ap.parse_args()

    from harness.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    v = scenario.vehicle
    raw = max(raw_jsbsim(args.raw_seconds, v.physics_hz, v.aircraft) for _ in range(2))
    raw_rtf = raw / v.physics_hz
    print(
        f"raw JSBSim ({v.aircraft}, {v.physics_hz:g} Hz): {raw:,.0f} steps/s = {raw_rtf:.0f}x "
        "real time"
    )

    best = None
    with tempfile.TemporaryDirectory(prefix="bench_sitl_run_") as tmp:
        for i in range(args.repeat):
            r = sitl_run(args.scenario, Path(tmp) / f"run{i}", args.plots)
            s = r["summary"]
            if not s:
                print(f"sitl run failed (exit {r['exit']}):\n{r['stderr']}", file=sys.stderr)
                return 1
            rtf = s["sim_time_s"] / r["cli_wall_s"]
            print(
                f"  run {i + 1}: exit {r['exit']}, {s['sim_time_s']:.1f} s sim in "
                f"{r['cli_wall_s']:.2f} s wall (whole `sitl run`) = {rtf:.1f}x; runner-measured "
                f"{s['realtime_factor']:.1f}x; vehicle loop {s['vehicle_reported_rtf']:.1f}x"
            )
            if best is None or rtf > best[0]:
                best = (rtf, s["realtime_factor"], s["vehicle_reported_rtf"], r["exit"])
    assert best is not None
    rtf, runner_rtf, loop_rtf, code = best
    print(f"sitl run {scenario.name} (both processes, recording on), best of {args.repeat}:")
    print(f"  whole command  : {rtf:7.1f}x real time  (ratio to raw JSBSim {rtf / raw_rtf:.3f})")
    print(f"  launch..stop   : {runner_rtf:7.1f}x real time  (ratio {runner_rtf / raw_rtf:.3f})")
    print(f"  vehicle loop   : {loop_rtf:7.1f}x real time  (ratio {loop_rtf / raw_rtf:.3f})")
    print(f"  raw JSBSim     : {raw_rtf:7.1f}x real time  ({raw:,.0f} steps/s)")
    print(f"  verdict of the last best run: exit {code}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
