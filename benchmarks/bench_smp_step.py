"""``SmpPolicy.step`` alone: CPU microseconds per control step of ``fly smp``'s policy.

The policy as ``fly smp`` builds it (N = 100, T = 1, learning phase after the washout) fed
synthetic hover-like estimates; CPU time (``time.process_time``: the VM is shared), best of
``--repeat`` runs of ``--steps`` steps. Compare source trees side by side in one run:

    python benchmarks/bench_smp_step.py --trees /work/main .

prints each tree's figure and its ratio to the first (each tree measured in its own
process, alternating).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path


def measure(steps: int, repeat: int) -> dict[str, float]:
    """us per step of SmpPolicy.step, best of ``repeat``; a checksum of the commands."""
    import numpy as np

    from controllers.link.estimate import Estimate
    from controllers.policies.smp import SmpConfig, SmpPolicy

    def estimate(k: int) -> Estimate:
        t = k / 36.0
        z = -2.0 - 0.3 * math.sin(0.5 * t)
        return Estimate(
            time_s=t, time_boot_ms=int(t * 1000), pos_ned_m=np.array([0.01, -0.02, z]),
            vel_ned_mps=np.array([0.0, 0.01, -0.15 * math.cos(0.5 * t)]),
            accel_ned_mps2=np.array([0.0, 0.0, 0.07 * math.sin(0.5 * t)]),
            quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), euler_rad=np.zeros(3),
            rates_frd_radps=np.zeros(3), agl_m=-z, agl_from_range=True, accel_from_imu=True,
            landed_state=2,
        )  # fmt: skip

    ests = [estimate(k) for k in range(steps)]
    best = math.inf
    checksum = 0.0
    for _ in range(repeat):
        policy = SmpPolicy(SmpConfig(delay_steps=1, washout_steps=300))
        policy.reset(ests[0])
        for est in ests[:400]:  # through the washout into learning
            policy.step(est, est.time_s)
        step = policy.step
        t0 = time.process_time()
        for est in ests:
            cmd, _ = step(est, est.time_s + 400 / 36.0)
        best = min(best, time.process_time() - t0)
        checksum = cmd.thrust_norm
    return {"us_per_step": best / steps * 1e6, "last_thrust": checksum}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--trees", nargs="+", help="source trees to compare (alternating)")
    ap.add_argument("--rounds", type=int, default=3, help="alternations with --trees")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if not args.trees:
        r = measure(args.steps, args.repeat)
        print(json.dumps(r) if args.json else f"SmpPolicy.step: {r['us_per_step']:.1f} us")
        return
    best: dict[str, float] = {}
    for _ in range(args.rounds):
        for tree in args.trees:
            env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
            cmd = [sys.executable, __file__, "--json", "--steps", str(args.steps)]
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            r = json.loads(out.stdout)
            best[tree] = min(best.get(tree, math.inf), r["us_per_step"])
            print(f"{tree}: {r['us_per_step']:.1f} us/step (last thrust {r['last_thrust']!r})")
    base = best[args.trees[0]]
    for tree, us in best.items():
        print(f"{tree}: best {us:.1f} us/step, x{us / base:.2f}")


if __name__ == "__main__":
    main()
