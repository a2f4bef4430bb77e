"""``sitl demo-fit``: fit a hover readout to a demonstration. The PID baseline flies, the
reservoir runs beside it, and W_out is the ridge regression of the PID's thrust on the reservoir
states (the regression readout of the paper's Fig. 1); then the fitted primitive flies the hover
test. In one process (:mod:`tuning.simplified_loop`).

The reservoir comes from a saved primitive (``--primitive``: its weights and configuration; its
W_out is replaced) or is drawn fresh with the ``fly smp`` defaults (``--units``, ``--seed``,
``--set FIELD=VALUE`` for SmpConfig fields). The demonstration includes 3 s halts every 25 s
(the vehicle holds the PID's last command), so it visits the errors the test produces. The saved
file flies over MAVLink with ``fly smp --load FITTED.npz``.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from controllers.learning.regression import ridge_fit
from controllers.policies.pid import PidConfig, PidPolicy
from controllers.policies.smp import SmpConfig, SmpPolicy

from .episodes import held_out_rmse
from .options import TuningInputError, apply_sets, load_primitive, parse_seeds
from .simplified_loop import recorded_flight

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


def demo_fit_command(a) -> int:
    """``sitl demo-fit`` (arguments: :func:`tuning.cli.add_demo_fit_parser`)."""
    t0 = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="sitl_demo_fit_"))
    try:
        demo_seeds, seeds = parse_seeds(a.demo_seeds), parse_seeds(a.eval_seeds)
        if a.primitive is not None:
            load_primitive(a.primitive)
        source = a.primitive or _fresh_primitive(a.units, a.seed, a.set, tmp / "fresh.npz")
    except (TuningInputError, ValueError) as exc:
        print(f"sitl demo-fit: error: {exc}", file=sys.stderr)
        return 2
    try:
        parts = [demonstration(source, s, a.demo_s) for s in demo_seeds]
    except RuntimeError as exc:
        print(f"sitl demo-fit: {exc}", file=sys.stderr)
        return 1
    states = np.vstack([s for s, _ in parts])
    thrust = np.concatenate([y for _, y in parts])
    policy = SmpPolicy(SmpConfig(load_path=str(source)))
    offset = float(policy.primitive.config.output_offset[0])
    w, r2 = fit_readout(states, thrust, offset, a.ridge)
    w_source = policy.primitive.get_params()
    report = {
        "source": str(a.primitive or "fresh"), "rows": len(thrust), "fit_r2": r2,
        "w_norm": float(np.linalg.norm(w)), "thrust_std": float(np.std(thrust)),
        "airborne_test_rmse_fitted": held_out_rmse(source, w, seeds, 15.0),
        "ground_test_rmse_fitted": held_out_rmse(source, w, seeds),
    }  # fmt: skip
    if np.any(w_source):
        report["airborne_test_rmse_source"] = held_out_rmse(source, w_source, seeds, 15.0)
        report["ground_test_rmse_source"] = held_out_rmse(source, w_source, seeds)
    if a.out is not None:
        policy.primitive.set_params(w)
        report["saved"] = str(policy.primitive.save(a.out))
    report["wall_s"] = time.perf_counter() - t0
    print(json.dumps(report, indent=1))
    return 0
