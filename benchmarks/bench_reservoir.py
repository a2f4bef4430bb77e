"""Reservoir / learner step cost, lambda-scaling spread, and the point-mass hover study.

    python benchmarks/bench_reservoir.py               # step costs + scaling spread (~10 s)
    python benchmarks/bench_reservoir.py --study 20    # + EH hover study, 20 seeds, N = 20, 100

Numbers are per control step, best of 5 repeats of 5000 steps, on whatever machine runs it.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from controllers.learning.config import HebbianConfig, ReservoirConfig
from controllers.learning.hebbian import ExploratoryHebbian
from controllers.learning.pointmass import PointMass, PointMassConfig, fly_hover
from controllers.learning.primitive import SensorimotorPrimitive, hover_config
from controllers.learning.reservoir import Reservoir

STEPS = 5000


def best_us(fn, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best / STEPS * 1e6


def bench_step(n: int) -> dict[str, float]:
    rng = np.random.default_rng(0)
    res = Reservoir(ReservoirConfig(n_units=n), rng)
    res.W_out[:] = rng.normal(0, 0.01, res.W_out.shape)
    u = np.array([0.1, 0.0, -0.2])

    def reservoir_only() -> None:
        for _ in range(STEPS):
            res.step(u)

    eh = ExploratoryHebbian(HebbianConfig(delay_steps=2), n, 1, np.random.default_rng(1))

    def reservoir_eh() -> None:
        for k in range(STEPS):
            eh.learn(float(k % 3) - 1.0, res.W_out)
            y = res.step(u)
            res.set_feedback(eh.explore(y, res.r))

    prim = SensorimotorPrimitive(hover_config(n_units=n), np.random.default_rng(2))
    prim.step_count = 400  # learning phase

    def primitive() -> None:
        for k in range(STEPS):
            prim.step(u, float(k % 3) - 1.0)

    return {
        "reservoir": best_us(reservoir_only),
        "reservoir+EH": best_us(reservoir_eh),
        "primitive": best_us(primitive),
    }


def scaling_spread(n: int, instances: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Spectral radius of lambda W_res under the paper's lambda = g/sqrt(pN), over instances;
    and lambda itself under spectral normalisation (how much the two disagree)."""
    rho_paper, lam_spectral = [], []
    for seed in range(instances):
        cfg = ReservoirConfig(n_units=n, scaling="paper", n_inputs=1)
        rho_paper.append(Reservoir(cfg, np.random.default_rng(seed)).spectral_radius)
        cfg = ReservoirConfig(n_units=n, scaling="spectral", n_inputs=1)
        lam_spectral.append(Reservoir(cfg, np.random.default_rng(seed)).lam)
    return np.array(rho_paper), np.array(lam_spectral)


def hover_run(args: tuple[int, int, bool]) -> dict[str, float]:
    seed, n, annealed = args
    cfg = hover_config(n_units=n, annealed=annealed)
    prim = SensorimotorPrimitive(cfg, np.random.default_rng(seed))
    plant = PointMass(PointMassConfig.quad_hover(), np.random.default_rng(seed + 10_000))
    log = fly_hover(prim, plant, 1.0, prim.schedule.end)
    takeoff = np.flatnonzero(log.altitude > 0.3)
    return {
        "rmse": log.test_rmse(1.0, last_s=60.0),
        "takeoff_s": float(takeoff[0] / 36.0) if takeoff.size else float("nan"),
        "w": float(log.w_norm[-1]),
    }


def study(seeds: int, workers: int) -> None:
    print(f"\nEH hover bootstrap on PointMassConfig.quad_hover(), hover_config(), {seeds} seeds")
    print(
        "(washout 300 steps, learn 547 s, test 120 s frozen; RMSE of the last 60 s; "
        "success = RMSE < 0.2 m; untrained baseline RMSE = 1.0 m)"
    )
    for n in (20, 100):
        for annealed in (True, False):
            t0 = time.perf_counter()
            with ProcessPoolExecutor(workers) as ex:
                out = list(ex.map(hover_run, [(s, n, annealed) for s in range(seeds)]))
            r = np.array([o["rmse"] for o in out])
            tk = np.array([o["takeoff_s"] for o in out])
            print(
                f"N={n:3d} anneal={annealed!s:5}: success {np.mean(r < 0.2):5.0%}  "
                f"RMSE median {np.median(r):.3f} q25 {np.quantile(r, 0.25):.3f} "
                f"q75 {np.quantile(r, 0.75):.3f} max {r.max():.2f}  "
                f"take-off median {np.nanmedian(tk):.0f} s  ({time.perf_counter() - t0:.0f} s wall)"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--study", type=int, default=0, metavar="SEEDS")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    print("per-step cost [us] (best of 5 x 5000 steps)")
    for n in (20, 100, 200):
        costs = bench_step(n)
        print(f"  N={n:3d}: " + "  ".join(f"{k} {v:6.1f}" for k, v in costs.items()))
    print("\nlambda scaling: spectral radius of (g/sqrt(pN)) W_res over 200 instances, g = 1.1")
    for n in (20, 100):
        rho, lam = scaling_spread(n)
        print(
            f"  N={n:3d}: paper scaling rho median {np.median(rho):.2f}, 5-95 % "
            f"[{np.quantile(rho, 0.05):.2f}, {np.quantile(rho, 0.95):.2f}], "
            f"min {rho.min():.2f} max {rho.max():.2f}; spectral lambda/(g/sqrt(pN)) "
            f"5-95 % [{np.quantile(lam, 0.05) / (1.1 / np.sqrt(0.1 * n)):.2f}, "
            f"{np.quantile(lam, 0.95) / (1.1 / np.sqrt(0.1 * n)):.2f}]"
        )
    if args.study:
        study(args.study, args.workers)


if __name__ == "__main__":
    main()
