"""Immediate rewards P_t for exploratory Hebbian learning, and episode costs for policy search.

The hover reward of the paper (V.A) is P_t = a_t sgn(e_t), e_t = p_d - p_t: it rewards
acceleration toward the setpoint and flips sharply when the setpoint is crossed. It needs only
the *sign* of the position error (weak demands on a vision-based position estimate) and the
acceleration (an IMU). Convention here: "up" positive (p is altitude, a the vertical acceleration
up); with NED data pass p = -down, a = -accel_down.
"""

from __future__ import annotations

import numpy as np


def sign_pm1(e: float | np.ndarray) -> float | np.ndarray:
    """sgn with values in {1, -1} (the paper's sgn e in {1, -1}): sgn(0) = +1."""
    return np.where(np.asarray(e) >= 0.0, 1.0, -1.0) if np.ndim(e) else (1.0 if e >= 0 else -1.0)


def hover_reward(accel_up: float, altitude: float, setpoint: float) -> float:
    """P_t = a_t sgn(p_d - p_t)."""
    return float(accel_up) * (1.0 if setpoint - altitude >= 0.0 else -1.0)


def rmse(values: np.ndarray, setpoint: float | np.ndarray) -> float:
    """Root-mean-square error of a trajectory against a setpoint (test-phase metric)."""
    values = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean((values - setpoint) ** 2))) if values.size else float("nan")


def episode_cost(
    altitude: np.ndarray,
    setpoint: float,
    command: np.ndarray | None = None,
    command_weight: float = 0.0,
    crashed: bool = False,
    crash_cost: float = 100.0,
) -> float:
    """Scalar cost J of an episode for policy search: altitude RMSE, plus an optional penalty on
    command variation (smoothness), plus a large constant if the episode crashed (so a crash is
    always worse than any flight, but costs stay finite for PI^BB's normalisation)."""
    j = rmse(altitude, setpoint)
    if command is not None and command_weight > 0.0 and len(command) > 1:
        j += command_weight * float(np.sqrt(np.mean(np.diff(np.asarray(command), axis=0) ** 2)))
    if crashed or not np.isfinite(j):
        j = crash_cost + (j if np.isfinite(j) else 0.0)
    return j
