"""Where an in-process run's time goes: one scenario under cProfile, grouped by concern.

    python benchmarks/profile_inprocess.py [--scenario scenarios/hover_bootstrap.toml]
                                           [--seed 2] [--out /tmp/profile_inprocess] [--top 25]

Runs the scenario once as ``sitl sweep`` runs a seed (in-process, no tlog) under ``cProfile``
and prints the wall time, the per-tick cost, the share of each concern (JSBSim, MAVLink framing
and decoding, the CSV logs, the learner, sensors, the session's and the vehicle's own Python)
by the functions' own time, and the top functions. cProfile adds its own cost per call, so the
shares are what matters, not the absolute microseconds; the run itself is not profiled twice.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

#: concern -> substrings of "file:function" that belong to it (first match wins)
GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("jsbsim (run, properties)", ("jsbsim", "dynamics/fdm.py")),
    ("mavlink encode (vehicle framer, telemetry)", ("mavlink/wire.py", "stream_encoders",
     "telemetry.py", "reply_encoders", "stream_scheduler", "server_output")),
    ("mavlink decode (datagram parser)", ("link_protocol/datagram.py", "server_input",
     "pymavlink")),
    ("controller link (session, estimate, setpoint)", ("controllers/link/",)),
    ("learner (reservoir, EH, policy)", ("controllers/learning/", "controllers/policies/")),
    ("csv logs (truth, controller)", ("recording.py", "controllers/log.py")),
    ("sensors + estimate", ("harness/sensors/",)),
    ("autopilot (commander)", ("harness/autopilot/",)),
    ("vehicle loop + events", ("harness/vehicle.py", "harness/events/", "harness/dynamics/")),
    ("numpy", ("numpy",)),
    ("in-memory link + scheduling", ("memory_link", "memory_wire", "controllers/link/memory",
     "greenlet", "inprocess")),
)  # fmt: skip


def _group(key: tuple[str, int, str]) -> str:
    where = f"{key[0]}:{key[2]}"
    for name, parts in GROUPS:
        if any(p in where for p in parts):
            return name
    if key[0] == "~":
        return "builtins (" + key[2].split(" ")[-1].strip("<>'") + ")"
    return "other python"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=Path("scenarios/hover_bootstrap.toml"))
    p.add_argument("--seed", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("/tmp/profile_inprocess"))
    p.add_argument("--top", type=int, default=25)
    a = p.parse_args(argv)

    from harness.runner.command_lines import VehicleOptions
    from harness.runner.inprocess import InProcessRun
    from harness.runner.run_paths import RunPaths
    from harness.scenario import load_scenario

    scenario = load_scenario(a.scenario)
    run = InProcessRun(
        scenario, RunPaths(a.out), seed=a.seed, pause_each_tick=False,
        vehicle_options=VehicleOptions(lockstep_spin_wall_s=0.0, tlog=False),
    )  # fmt: skip
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    run.reset()
    run.run_to_end()
    prof.disable()
    wall = time.perf_counter() - t0
    ticks = run.vehicle_result.ticks if run.vehicle_result else 0
    run.close()
    stats = pstats.Stats(prof)
    total = sum(v[2] for v in stats.stats.values())  # own time of every function
    groups: dict[str, float] = {}
    for key, (_cc, _nc, tt, _ct, _callers) in stats.stats.items():
        g = _group(key)
        groups[g] = groups.get(g, 0.0) + tt
    print(f"{a.scenario} seed {a.seed}: {wall:.2f} s wall under cProfile, {ticks} ticks, "
          f"{1e6 * wall / max(ticks, 1):.0f} us per tick (profiled)")  # fmt: skip
    print(f"{'concern':48} {'own time s':>10} {'share':>7}")
    for g, tt in sorted(groups.items(), key=lambda x: -x[1]):
        print(f"{g:48} {tt:10.2f} {100 * tt / total:6.1f}%")
    print()
    stats.sort_stats("tottime").print_stats(a.top)
    return 0


if __name__ == "__main__":
    sys.exit(main())
