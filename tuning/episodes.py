"""The episodes the policy search scores and the held-out test it is judged by, flown in process
(:mod:`tuning.simplified_loop`) with a saved primitive and a given readout ``theta``.

An episode: the frozen primitive (``fly smp --load``) takes off from the ground (or takes over
from a PID hover at ``handover_s``), holds 2 m, is halted at ``halts`` (the vehicle holds the last
command); cost = altitude RMSE over [``cost_from_s``, end] (+ 10 if it crashes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from controllers.policies.pid import PidConfig, PidPolicy
from controllers.policies.smp import SmpConfig, SmpPolicy

from .simplified_loop import fly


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


def _episode_job(args: tuple) -> float:
    return episode_cost(*args)


def held_out_rmse(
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
