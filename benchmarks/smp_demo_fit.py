"""Fit a hover readout to a demonstration: the PID baseline flies, the reservoir runs beside it,
and W_out is the ridge regression of the PID's thrust on the reservoir states (the regression
readout of the paper's Fig. 1), then the fitted primitive flies the hover test.

The JSBSim vehicle in one process (``smp_inprocess``). The reservoir comes from a saved primitive
(``--primitive``: its weights and configuration; its W_out is replaced) or is drawn fresh with
the ``fly smp`` defaults (``--units``, ``--seed``, ``--set FIELD=VALUE`` for SmpConfig fields).
The demonstration includes 3 s halts every 25 s (the vehicle holds the PID's last command), so
it visits the errors the test produces. The saved file flies over MAVLink with
``fly smp --load FITTED.npz``.

    python benchmarks/smp_demo_fit.py [--primitive P.npz | --units 100 --seed 0 --set ...]
        [--demo-s 400] [--demo-seeds 900,901] [--ridge 1e-2] [--eval-seeds 100-103]
        [--out fitted.npz]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from smp_inprocess import apply_sets, parse_seeds, recorded_flight
from smp_refine import test_rmse

from controllers.learning.regression import ridge_fit
from controllers.policies.pid import PidConfig, PidPolicy
from controllers.policies.smp import SmpConfig, SmpPolicy

#: the demonstration's halts: 3 s every 25 s from 30 s on
HALT_EVERY_S, HALT_S = 25.0, 3.0


def demonstration(
    primitive: Path, seed: int, duration_s: float, from_s: float = 15.0
) -> tuple[np.ndarray, np.ndarray]:
    """States r (T, N) of ``primitive``'s reservoir and the PID's thrust (T,) over one PID flight
    (from ``from_s``, after take-off), step for step."""
    halts = tuple((t, HALT_S) for t in np.arange(30.0, duration_s - 10.0, HALT_EVERY_S))
    pilot = PidPolicy(PidConfig(alt_sp_m=SmpConfig.alt_sp_m))
    r, run = recorded_flight(primitive, seed, duration_s, halts, from_s, pilot, handover_s=1e12)
    if run["crashed_at"] is not None:
        raise RuntimeError(f"the PID demonstration crashed at {run['crashed_at']:.1f} s")
    return r, run["thrust"]


def fit_readout(
    states: np.ndarray, thrust: np.ndarray, offset: float, ridge: float
) -> tuple[np.ndarray, float]:
    """W_out (flat) and the fit's R^2 on the demonstration."""
    w = ridge_fit(states, thrust, ridge=ridge, offset=offset).ravel()
    resid = thrust - offset - states @ w
    r2 = 1.0 - float(np.var(resid) / np.var(thrust)) if np.var(thrust) > 0 else float("nan")
    return w, r2


def _fresh_primitive(units: int, seed: int, sets: list[str], path: Path) -> Path:
    cfg = apply_sets(SmpConfig(n_units=units, seed=seed, delay_steps=1), sets)
    policy = SmpPolicy(cfg)  # delay given: the primitive exists at once, W_out = 0
    return policy.primitive.save(path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--primitive", type=Path, default=None)
    p.add_argument("--units", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    p.add_argument("--demo-s", type=float, default=400.0)
    p.add_argument("--demo-seeds", default="900,901")
    p.add_argument("--ridge", type=float, default=1e-2)
    p.add_argument("--eval-seeds", default="100-103")
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    t0 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="smp_demo_fit_"))
    source = a.primitive or _fresh_primitive(a.units, a.seed, a.set, tmp / "fresh.npz")
    parts = [demonstration(source, s, a.demo_s) for s in parse_seeds(a.demo_seeds)]
    states = np.vstack([s for s, _ in parts])
    thrust = np.concatenate([y for _, y in parts])
    policy = SmpPolicy(SmpConfig(load_path=str(source)))
    offset = float(policy.primitive.config.output_offset[0])
    w, r2 = fit_readout(states, thrust, offset, a.ridge)
    seeds = parse_seeds(a.eval_seeds)
    w_source = policy.primitive.get_params()
    report = {
        "source": str(a.primitive or "fresh"), "rows": len(thrust), "fit_r2": r2,
        "w_norm": float(np.linalg.norm(w)), "thrust_std": float(np.std(thrust)),
        "airborne_test_rmse_fitted": test_rmse(source, w, seeds, 15.0),
        "ground_test_rmse_fitted": test_rmse(source, w, seeds),
    }  # fmt: skip
    if np.any(w_source):
        report["airborne_test_rmse_source"] = test_rmse(source, w_source, seeds, 15.0)
        report["ground_test_rmse_source"] = test_rmse(source, w_source, seeds)
    if a.out is not None:
        policy.primitive.set_params(w)
        report["saved"] = str(policy.primitive.save(a.out))
    report["wall_s"] = time.perf_counter() - t0
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
