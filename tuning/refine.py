"""``sitl refine``: episodic policy-search refinement of an EH-learned hover primitive (PI^BB or
diagonal CMA-ES), warm-started from its weights, on the JSBSim vehicle in one process
(:mod:`tuning.simplified_loop`).

Every candidate of one update flies the same noise seeds (common random numbers); the episodes
and their cost are :mod:`tuning.episodes`', the optional search directions
:mod:`tuning.subspace`'s. Before/after: the paper-style test (3 halts of 3 s) on held-out seeds.
The trace goes to stderr, one JSON line per update; the report (JSON) to stdout; ``--out`` saves
the refined primitive, which ``fly smp --load`` flies over MAVLink.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from controllers.learning.config import CmaConfig, PiBBConfig
from controllers.learning.policy_search import DiagonalCma, PiBB
from controllers.policies.smp import SmpConfig, SmpPolicy

from .episodes import _episode_job, held_out_rmse
from .options import TuningInputError, load_primitive, parse_halts, parse_seeds
from .subspace import DIRECT_NAMES, SUBSPACE_SCALES, subspace_from_flight, with_direct_readout


def refine_command(a) -> int:
    """``sitl refine`` (arguments: :func:`tuning.cli.add_refine_parser`)."""
    try:
        return _refine(a)
    except TuningInputError as exc:
        print(f"sitl refine: error: {exc}", file=sys.stderr)
        return 2


def _refine(a) -> int:
    t_start = time.perf_counter()
    policy = load_primitive(a.primitive)
    theta0 = policy.primitive.get_params()
    halts = parse_halts(a.halts, a.halt_at)
    try:
        seeds = parse_seeds(a.eval_seeds)
    except ValueError as exc:
        raise TuningInputError(f"--eval-seeds: {exc}") from None
    subspace = None
    primitive = a.primitive  # the file the episodes load (with the direct readout if in_*)
    scratch = tempfile.TemporaryDirectory(prefix="sitl_refine-")
    if a.subspace:
        names = [n.strip() for n in a.subspace.split(",") if n.strip()]
        unknown = [n for n in names if n not in SUBSPACE_SCALES]
        if unknown or not names:
            raise TuningInputError(
                f"--subspace: unknown {unknown}; choose from {list(SUBSPACE_SCALES)}"
            )
        subspace = subspace_from_flight(
            a.primitive, theta0, names, 1000, a.episode_s, halts, a.cost_from, a.handover
        )
        if any(n in DIRECT_NAMES for n in names):
            primitive = with_direct_readout(a.primitive, Path(scratch.name))
            policy = SmpPolicy(SmpConfig(load_path=str(primitive)))
            theta0 = subspace.theta0
        x0, sigma0 = np.zeros(subspace.dim), a.sigma0
    else:
        x0, sigma0 = theta0, a.sigma0 * (float(np.sqrt(np.mean(theta0**2))) or 1e-3)

    def to_theta(x: np.ndarray) -> np.ndarray:
        return subspace.theta(x) if subspace is not None else x

    rng = np.random.default_rng(a.seed)
    if a.method == "pibb":
        opt = PiBB(x0, PiBBConfig(population=a.population, sigma0=sigma0), rng)
    else:
        opt = DiagonalCma(x0, CmaConfig(sigma0=sigma0, population=a.population), rng)
    trace = []
    m = max(1, a.seeds_per_candidate)
    pool = ProcessPoolExecutor(a.workers) if a.workers > 1 else None
    mapper = pool.map if pool is not None else map

    def mean_costs(thetas: list[np.ndarray], seeds: list[int]) -> list[float]:
        jobs = [(primitive, to_theta(th), sd, a.episode_s, halts, a.cost_from, a.handover)
                for th in thetas for sd in seeds]  # fmt: skip
        flat = list(mapper(_episode_job, jobs))
        return [float(np.mean(flat[i * len(seeds) : (i + 1) * len(seeds)]))
                for i in range(len(thetas))]  # fmt: skip

    fixed = a.train_seeds == "fixed"
    best_x, best_cost = x0, math.inf
    if fixed:
        best_cost = mean_costs([x0], list(range(1000, 1000 + m)))[0]
        trace.append({"update": -1, "mean_theta": best_cost})
        print(json.dumps(trace[-1]), file=sys.stderr)
    for u in range(a.updates):
        ep_seeds = [1000 + (0 if fixed else u * m) + j for j in range(m)]
        cands = opt.ask()
        costs = mean_costs(cands, ep_seeds)
        opt.tell(costs)
        mean_cost = mean_costs([opt.mean], ep_seeds)[0]
        if fixed and mean_cost < best_cost:
            best_x, best_cost = opt.mean.copy(), mean_cost
        trace.append({"update": u, "min": min(costs), "median": float(np.median(costs)),
                      "mean_theta": mean_cost})  # fmt: skip
        print(json.dumps(trace[-1]), file=sys.stderr)
    # fixed seeds: the best mean on the one objective; fresh seeds: the last mean
    final_x = best_x if fixed else opt.mean
    refined = to_theta(final_x)
    before = held_out_rmse(primitive, theta0, seeds)
    after = held_out_rmse(primitive, refined, seeds)
    air_before = held_out_rmse(primitive, theta0, seeds, a.handover) if a.handover > 0 else None
    air_after = held_out_rmse(primitive, refined, seeds, a.handover) if a.handover > 0 else None
    if pool is not None:
        pool.shutdown()
    report = {
        "method": a.method, "updates": a.updates, "population": a.population,
        "seeds_per_candidate": m, "train_seeds": a.train_seeds, "handover_s": a.handover,
        "subspace": (
            dict(zip(subspace.names, map(float, final_x), strict=True))
            if subspace is not None else None
        ),
        "episodes": (a.updates * (a.population + 1) + fixed) * m, "trace": trace,
        "test_rmse_before": before, "test_rmse_after": after,
        "median_before": float(np.median(before)), "median_after": float(np.median(after)),
        "ratio": float(np.median(after) / np.median(before)) if np.median(before) else math.nan,
        "airborne_test_rmse_before": air_before, "airborne_test_rmse_after": air_after,
        "airborne_ratio": (
            float(np.median(air_after) / np.median(air_before)) if air_before else None
        ),
        "wall_s": time.perf_counter() - t_start,
    }  # fmt: skip
    if a.out is not None:
        policy.primitive.set_params(refined)
        policy.primitive.save(a.out)
        report["saved"] = str(a.out)
    scratch.cleanup()
    print(json.dumps(report, indent=1))
    return 0
