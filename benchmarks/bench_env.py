"""The Gymnasium env's throughput against raw JSBSim, side by side in one run (issue 21, item 3).

    python benchmarks/bench_env.py [--sim-seconds 60] [--repeat 3] [--scenario PATH]
                                   [--dialect px4|ardupilot]

Each repeat measures, back to back in this process (one CPU, as one env runs):

1. raw: the shipped F450 in JSBSim (``FGFDMExec.run()`` at 360 Hz, no Python per step) for
   ``--sim-seconds`` of sim time: the physics floor;
2. env: ``smp_sitl/Hover-v0`` stepped by a PD height hold for the same sim time (episodes
   back to back; ``reset`` timed apart and also counted in ``with_resets``);
3. core: the same scenario run by :class:`~harness.runner.inprocess.InProcessRun` with its own
   ``fly`` policy and no pauses (``sitl run --in-process``'s loop), for where the env's own
   cost starts.

Speeds are sim-seconds per wall-second; the ratio env / raw is the issue's figure (target
>= 0.35). The machine's speed drifts (benchmarks/README.md): only the per-repeat ratios and
their medians mean anything. Prints one JSON document.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

PHYSICS_HZ = 360.0


def _raw_f450_wall_s(steps: int) -> float:
    """Wall seconds of ``steps`` bare ``run()`` calls of JSBSim's shipped F450 at 360 Hz,
    trimmed at its hover command (as benchmarks/bench_sweep_floor.py measures the floor)."""
    from bench_sweep_floor import raw_f450_fdm  # run as a script: benchmarks/ is on sys.path

    fdm = raw_f450_fdm()
    run = fdm.run
    t0 = time.perf_counter()
    for _ in range(steps):
        run()
    return time.perf_counter() - t0


def _pd(obs) -> list[float]:
    """Level attitude, thrust from the height error and the sink rate (obs layout: spaces.py)."""
    thrust = 0.63 + 0.15 * float(obs[13]) + 0.3 * float(obs[5])
    return [0.0, 0.0, 0.0, min(max(thrust, 0.0), 1.0)]


def _env_rate(env, sim_s: float, seed: int) -> dict:
    """Step ``env`` for ``sim_s`` of sim time: wall of the steps, of the resets, step count."""
    steps, step_wall, reset_wall, episodes, done_sim = 0, 0.0, 0.0, 0, 0.0
    while done_sim < sim_s:
        t0 = time.perf_counter()
        obs, info = env.reset(seed=seed + episodes)
        reset_wall += time.perf_counter() - t0
        episodes += 1
        t_start = info["sim_time_s"]
        t0 = time.perf_counter()
        while True:
            obs, _r, term, trunc, info = env.step(_pd(obs))
            steps += 1
            if term or trunc or done_sim + info["sim_time_s"] - t_start >= sim_s:
                break
        step_wall += time.perf_counter() - t0
        done_sim += info["sim_time_s"] - t_start
    return {"sim_s": done_sim, "steps": steps, "episodes": episodes,
            "step_wall_s": step_wall, "reset_wall_s": reset_wall}  # fmt: skip


def _core_rate(scenario, sim_s: float) -> float:
    """Sim-s per wall-s of the scenario's own in-process run (no pauses), ``sim_s`` long."""
    from harness.runner.command_lines import VehicleOptions
    from harness.runner.inprocess import InProcessRun
    from harness.runner.run_paths import RunPaths
    from harness.scenario.schema import override

    sc = override(scenario, duration_s=sim_s)
    with tempfile.TemporaryDirectory() as tmp:
        run = InProcessRun(sc, RunPaths(Path(tmp)), seed=0, pause_each_tick=False,
                           vehicle_options=VehicleOptions(tlog=False))  # fmt: skip
        t0 = time.perf_counter()
        run.reset()
        run.run_to_end()
        wall = time.perf_counter() - t0
        run.close()
    return sim_s / wall


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sim-seconds", type=float, default=60.0)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--scenario", type=Path, default=None, help="default: the env's own")
    p.add_argument("--dialect", choices=("px4", "ardupilot"), default=None)
    a = p.parse_args(argv)

    # JSBSim's C++ banner goes to stdout: keep stdout for the JSON document
    out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    import gymnasium as gym

    import harness.envs
    from harness.envs.hover import DEFAULT_SCENARIO
    from harness.scenario import load_scenario

    env = gym.make(harness.envs.HOVER_ID, scenario=a.scenario, dialect=a.dialect)
    scenario = load_scenario(a.scenario or DEFAULT_SCENARIO)
    raw_steps = round(a.sim_seconds * PHYSICS_HZ)
    repeats = []
    for k in range(a.repeat):
        raw = a.sim_seconds / _raw_f450_wall_s(raw_steps)
        e = _env_rate(env, a.sim_seconds, seed=100 * k)
        core = _core_rate(scenario, a.sim_seconds)
        env_rate = e["sim_s"] / e["step_wall_s"]
        with_resets = e["sim_s"] / (e["step_wall_s"] + e["reset_wall_s"])
        repeats.append({
            "raw_f450_sim_s_per_wall_s": raw,
            "env_sim_s_per_wall_s": env_rate,
            "env_with_resets_sim_s_per_wall_s": with_resets,
            "env_steps_per_wall_s": e["steps"] / e["step_wall_s"],
            "env_reset_wall_s": e["reset_wall_s"] / e["episodes"],
            "core_sim_s_per_wall_s": core,
            "ratio_env_to_raw": env_rate / raw,
            "ratio_env_with_resets_to_raw": with_resets / raw,
            "ratio_core_to_raw": core / raw,
        })  # fmt: skip
    env.close()
    med = {k: statistics.median(r[k] for r in repeats) for k in repeats[0]}
    print(json.dumps({
        "scenario": str(a.scenario or DEFAULT_SCENARIO),
        "sim_seconds": a.sim_seconds,
        "control_period_s": 1.0 / scenario.vehicle.control_hz,
        "repeats": repeats,
        "median": med,
        "target_ratio_env_to_raw": 0.35,
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
    }, indent=1), file=out)  # fmt: skip
    out.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
