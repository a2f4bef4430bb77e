"""Episodic policy-search refinement of an EH-learned hover primitive (PI^BB or diagonal CMA-ES),
warm-started from its weights, on the JSBSim vehicle in one process (``smp_inprocess``).

An episode: the frozen primitive (``fly smp --load``) takes off from the ground, holds 2 m, and is
halted for 2 s at ``--halt-at`` (the vehicle holds the last command); cost = altitude RMSE over
[``--cost-from``, end] (+ 10 if it crashes). All candidates of one update fly the same noise seed
(common random numbers). Before/after: the paper-style test (3 halts of 3 s) on held-out seeds.

    python benchmarks/smp_refine.py RUN_DIR/primitive.npz [--method pibb|cma] [--updates 8]
        [--population 8] [--episode-s 30] [--halts T:D,...] [--seeds-per-candidate M]
        [--train-seeds fresh|fixed] [--subspace bias,alt,vel,in_alt,in_vel] [--workers W]
        [--handover T_S] [--eval-seeds 100-103] [--out refined.npz]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from smp_inprocess import fly, parse_seeds, recorded_flight

from controllers.learning.config import CmaConfig, PiBBConfig
from controllers.learning.policy_search import DiagonalCma, PiBB, ReadoutSubspace
from controllers.policies.pid import PidConfig, PidPolicy
from controllers.policies.smp import SmpConfig, SmpPolicy


def episode_cost(
    primitive: Path,
    theta: np.ndarray,
    seed: int,
    duration_s: float,
    halts,
    cost_from_s: float,
    handover_s: float = 0.0,
) -> float:
    """Altitude RMSE over [cost_from_s, end] of one episode (+ 10 on a crash). ``handover_s``
    > 0: the PID baseline takes off and hovers, the primitive takes over at ``handover_s``."""
    cfg = SmpConfig(load_path=str(primitive), seed=seed)
    policy = SmpPolicy(cfg)
    policy.primitive.set_params(theta)
    pilot = PidPolicy(PidConfig(alt_sp_m=cfg.alt_sp_m)) if handover_s > 0 else None
    run = fly(
        cfg, seed, duration_s, policy=policy, pauses=halts, pilot=pilot, handover_s=handover_s
    )
    if run["crashed_at"] is not None:
        return 10.0 + (duration_s - run["crashed_at"]) / duration_s
    t, agl = run["t"], run["agl"]
    m = (t >= cost_from_s) & (t > 0)
    return float(np.sqrt(np.mean((agl[m] - cfg.alt_sp_m) ** 2)))


#: thrust change per unit of each subspace coordinate (``--subspace``): at the mean state, per
#: metre of altitude error, per m/s of climb rate (decoded from the states, or read straight from
#: the inputs through the direct readout: ``in_alt``, ``in_vel``)
SUBSPACE_SCALES = {"bias": 0.0003, "alt": 0.02, "vel": 0.01, "in_alt": 0.02, "in_vel": 0.01}
DIRECT_NAMES = ("in_alt", "in_vel")


def direct_rows(names: list[str], input_scales, alt_sp_m: float) -> np.ndarray:
    """Rows over W_direct (1 x [p, v, a, 1], inputs divided by ``input_scales``) for the
    ``in_*`` directions: ``in_alt`` = +scale thrust per metre below ``alt_sp_m`` (a -scale
    gain on p and +scale x alt_sp_m on the constant), ``in_vel`` = -scale thrust per m/s of
    climb."""
    rows = []
    for name in names:
        row = np.zeros(len(input_scales) + 1)
        k = SUBSPACE_SCALES[name]
        if name == "in_alt":
            row[0], row[-1] = -k * input_scales[0], k * alt_sp_m
        else:
            row[1] = -k * input_scales[1]
        rows.append(row)
    return np.array(rows)


def with_direct_readout(primitive: Path, out_dir: Path) -> Path:
    """A copy of ``primitive`` with the direct readout switched on (W_direct = 0: it flies the
    same), for the ``in_*`` directions."""
    policy = SmpPolicy(SmpConfig(load_path=str(primitive)))
    policy.primitive.enable_direct_readout()
    return policy.primitive.save(out_dir / f"{primitive.stem}-direct.npz")


def subspace_from_flight(
    primitive: Path,
    theta0: np.ndarray,
    names: list[str],
    seed: int,
    duration_s: float,
    halts,
    from_s: float,
    handover_s: float = 0.0,
) -> ReadoutSubspace:
    """:meth:`ReadoutSubspace.from_states` on the states of one episode flown with ``theta0``
    (from ``from_s``): ``alt`` decodes the altitude error setpoint - agl [m], ``vel`` the climb
    rate [m/s] (from agl, 1/36 s differences)."""
    alt_sp_m = SmpConfig.alt_sp_m
    pilot = PidPolicy(PidConfig(alt_sp_m=alt_sp_m)) if handover_s > 0 else None
    r, run = recorded_flight(
        primitive, seed, duration_s, halts, from_s, pilot, handover_s, theta=theta0
    )
    targets = {"alt": alt_sp_m - run["agl"], "vel": run["climb_mps"]}
    state_names = [n for n in names if n not in DIRECT_NAMES]
    scales = {name: SUBSPACE_SCALES[name] for name in state_names}
    sub = ReadoutSubspace.from_states(theta0, r, targets, scales)
    in_names = [n for n in names if n in DIRECT_NAMES]
    if not in_names:
        return sub
    # theta = [W_out, W_direct]: the state directions leave W_direct alone, the in_* ones W_out
    input_scales = SmpPolicy(SmpConfig(load_path=str(primitive))).primitive.config.input_scales
    rows_in = direct_rows(in_names, input_scales, alt_sp_m)
    basis = np.block([
        [sub.basis, np.zeros((sub.dim, rows_in.shape[1]))],
        [np.zeros((len(rows_in), theta0.size)), rows_in],
    ])  # fmt: skip
    theta0_all = np.concatenate([theta0, np.zeros(rows_in.shape[1])])
    return ReadoutSubspace(theta0_all, basis, [*sub.names, *in_names])


def _episode_job(args: tuple) -> float:
    return episode_cost(*args)


def test_rmse(
    primitive: Path, theta: np.ndarray, seeds: list[int], handover_s: float = 0.0
) -> list[float]:
    """The hover_bootstrap test: 120 s, halts of 3 s at +30, +60, +90 s, RMSE over all of it.

    From the ground (``handover_s`` = 0: washout 8.3 s, RMSE from 10 s after it, take-off
    included) or, as in the scenario, airborne: a PID hover hands over at ``handover_s`` and the
    120 s start there.
    """
    t0 = handover_s if handover_s > 0 else 8.3
    halts = ((t0 + 30, 3.0), (t0 + 60, 3.0), (t0 + 90, 3.0))
    cost_from = t0 if handover_s > 0 else t0 + 10
    return [
        episode_cost(primitive, theta, s, t0 + 120 + 10, halts, cost_from, handover_s)
        for s in seeds
    ]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("primitive", type=Path)
    p.add_argument("--method", choices=("pibb", "cma"), default="pibb")
    p.add_argument("--updates", type=int, default=8)
    p.add_argument("--population", type=int, default=8)
    p.add_argument("--sigma0", type=float, default=0.3, help="x RMS of the initial weights")
    p.add_argument("--episode-s", type=float, default=30.0)
    p.add_argument("--halt-at", type=float, default=20.0)
    p.add_argument(
        "--halts",
        default=None,
        metavar="T:D,...",
        help="episode halts (t_s:duration_s, comma separated); default: one 2 s halt at --halt-at",
    )
    p.add_argument("--cost-from", type=float, default=12.0)
    p.add_argument(
        "--handover",
        type=float,
        default=0.0,
        metavar="T_S",
        help="episodes start in a PID hover and the primitive takes over at T_S (0: from the "
        "ground); the held-out test is then flown both from the ground and handed over",
    )
    p.add_argument(
        "--seeds-per-candidate",
        type=int,
        default=1,
        metavar="M",
        help="cost = mean over M episode seeds (the same M for every candidate of an update)",
    )
    p.add_argument(
        "--train-seeds",
        choices=("fresh", "fixed"),
        default="fresh",
        help="episode seeds: new ones each update (fresh) or the same M for every update "
        "(fixed: one deterministic objective, so the mean's cost is comparable across updates "
        "and the best mean is kept)",
    )
    p.add_argument(
        "--subspace",
        default=None,
        metavar="NAMES",
        help="search only these directions of the readout (comma separated: bias, alt, vel "
        "made from the states of one training episode flown with the EH weights; in_alt, in_vel "
        "through the direct readout of the inputs, which starts at 0; coordinate units: thrust "
        "0.0003 at the mean state, 0.02 per m of altitude error, 0.01 per m/s), with --sigma0 "
        "in those units; default: all weights of W_out",
    )
    p.add_argument("--workers", type=int, default=1, help="episodes flown in parallel")
    p.add_argument("--eval-seeds", default="100-103")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    t_start = time.perf_counter()
    policy = SmpPolicy(SmpConfig(load_path=str(a.primitive)))
    theta0 = policy.primitive.get_params()
    halts = (
        tuple(tuple(float(x) for x in h.split(":")) for h in a.halts.split(","))
        if a.halts
        else ((a.halt_at, 2.0),)
    )
    subspace = None
    primitive = a.primitive  # the file the episodes load (with the direct readout if in_*)
    scratch = tempfile.TemporaryDirectory(prefix="smp_refine-")
    if a.subspace:
        names = [n.strip() for n in a.subspace.split(",") if n.strip()]
        unknown = [n for n in names if n not in SUBSPACE_SCALES]
        if unknown:
            p.error(f"--subspace: unknown {unknown}; choose from {list(SUBSPACE_SCALES)}")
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
    seeds = parse_seeds(a.eval_seeds)
    before = test_rmse(primitive, theta0, seeds)
    after = test_rmse(primitive, refined, seeds)
    air_before = test_rmse(primitive, theta0, seeds, a.handover) if a.handover > 0 else None
    air_after = test_rmse(primitive, refined, seeds, a.handover) if a.handover > 0 else None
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


if __name__ == "__main__":
    sys.exit(main())
