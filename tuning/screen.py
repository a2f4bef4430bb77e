"""``sitl screen``: the hover bootstrap over many seeds in process (:mod:`tuning.simplified_loop`),
each run judged as ``scenarios/hover_bootstrap.toml`` judges it: a tuning aid for choosing the
learner's priors (``--set FIELD=VALUE`` of :class:`~controllers.policies.smp.SmpConfig`) before a
``sitl sweep`` over MAVLink confirms them.

One JSON line per seed on stdout (passed, test RMSE, RMSE before the first halt, worst error,
take-off time, crash time, delay found, |W_out| at the end, wall time), then a summary line on
stderr.
"""

from __future__ import annotations

import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np

from controllers.policies.smp import SmpConfig

from .simplified_loop import PAUSES, fly


def judge(run: dict, cfg: SmpConfig, test_from_s: float, rmse_max: float) -> dict:
    t, agl = run["t"], run["agl"]
    valid = t > 0
    air = valid & (agl > 0.3)
    takeoff = None
    # first sustained clearance: above 0.3 m for 5 s
    above = np.convolve(air.astype(float), np.ones(180), "valid") >= 180
    if above.any():
        takeoff = float(t[int(np.argmax(above))])
    m = valid & (t >= test_from_s)
    rmse = float(np.sqrt(np.mean((agl[m] - cfg.alt_sp_m) ** 2))) if m.any() else math.nan
    pre = valid & (t >= test_from_s) & (t < PAUSES[0][0])
    rmse_pre = float(np.sqrt(np.mean((agl[pre] - cfg.alt_sp_m) ** 2))) if pre.any() else math.nan
    err_max = float(np.max(np.abs(agl[m] - cfg.alt_sp_m))) if m.any() else math.nan
    passed = run["crashed_at"] is None and rmse < rmse_max and takeoff is not None
    return {
        "passed": bool(passed), "rmse": rmse, "rmse_pre_halt": rmse_pre, "err_max": err_max,
        "takeoff_s": takeoff,
        "crashed_at": run["crashed_at"], "delay": run["delay"],
        "w_end": float(run["w"][valid][-1]) if valid.any() else math.nan,
    }  # fmt: skip


def _one(args: tuple) -> dict:
    cfg, seed, duration, test_from, rmse_max, noise_free = args
    cfg = replace(cfg, seed=seed)
    t0 = time.perf_counter()
    res = judge(fly(cfg, seed, duration, noise_free), cfg, test_from, rmse_max)
    res["seed"], res["wall_s"] = seed, time.perf_counter() - t0
    return res


def screen(
    cfg: SmpConfig,
    seeds: list[int],
    duration_s: float,
    rmse_max: float,
    workers: int,
    noise_free: bool = False,
) -> list[dict]:
    """One judged run per seed (``workers`` processes); results in seed order."""
    test_from = 0.2 + 5 + 8.33 + cfg.learning_s
    jobs = [(cfg, s, duration_s, test_from, rmse_max, noise_free) for s in seeds]
    if workers <= 1:
        return [_one(job) for job in jobs]
    with ProcessPoolExecutor(workers) as ex:
        return list(ex.map(_one, jobs))


def summary_line(results: list[dict]) -> str:
    ok = [r for r in results if r["passed"]]
    crashed = [r["seed"] for r in results if r["crashed_at"] is not None]
    rm = [r["rmse"] for r in results]  # NaN for a run that crashed before the test
    return (
        f"passed {len(ok)}/{len(results)}; crashed {len(crashed)} {crashed}; rmse median "
        f"{np.nanmedian(rm) if not np.isnan(rm).all() else math.nan:.3f}; takeoff median "
        f"{np.median([r['takeoff_s'] or math.inf for r in results]):.1f} s; "
        f"wall/run {np.mean([r['wall_s'] for r in results]):.1f} s"
    )


def screen_command(a) -> int:
    """``sitl screen`` (arguments: :func:`tuning.cli.add_screen_parser`)."""
    from .options import apply_sets, parse_seeds

    try:
        seeds = parse_seeds(a.seeds)
        base = SmpConfig(n_units=a.units, delay_steps=None, learning_s=a.learn_s)
        cfg = apply_sets(base, a.set)
    except ValueError as exc:
        print(f"sitl screen: error: {exc}", file=sys.stderr)
        return 2
    results = screen(cfg, seeds, a.duration, a.rmse_max, a.workers, a.noise_free)
    for r in results:
        print(json.dumps(r))
    print(f"sitl screen: {summary_line(results)}", file=sys.stderr)
    return 0
