"""The hover environment's action and observation: their layouts, units, limits and spaces.

Written once here so that the env, its docs (docs/gymnasium.md) and its tests read the same
tables. Units SI, frames local NED (origin: the start point on the ground) and body FRD, as in
fly's :class:`~controllers.link.estimate.Estimate`, which the observation is read from.

Action: what fly's :class:`~controllers.policies.AttitudeThrust` carries, the setpoint of the
autopilot's attitude loop (SET_ATTITUDE_TARGET): roll and pitch [rad] within fly's default
``--max-tilt-deg`` 30, an absolute yaw angle [rad], and the raw collective ``thrust_norm`` 0..1.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

#: fly's default ``--max-tilt-deg`` [deg]: the action space's roll/pitch bound
MAX_TILT_DEG = 30.0
_TILT_RAD = math.radians(MAX_TILT_DEG)

#: (name, low, high, meaning) of each action component, in order
ACTION_FIELDS: tuple[tuple[str, float, float, str], ...] = (
    ("roll_rad", -_TILT_RAD, _TILT_RAD, "roll angle setpoint, right side down positive [rad]"),
    ("pitch_rad", -_TILT_RAD, _TILT_RAD, "pitch angle setpoint, nose up positive [rad]"),
    ("yaw_rad", -math.pi, math.pi, "yaw angle setpoint (absolute heading, 0 = north) [rad]"),
    ("thrust_norm", 0.0, 1.0, "raw collective thrust, the dead band included [0..1]"),
)  # fmt: skip

#: (name, meaning) of each observation component, in order (float32)
OBSERVATION_FIELDS: tuple[tuple[str, str], ...] = (
    ("pos_n_m", "position north of the start point [m]"),
    ("pos_e_m", "position east of the start point [m]"),
    ("pos_d_m", "position down from the start point [m] (negative: above it)"),
    ("vel_n_mps", "velocity north [m/s]"),
    ("vel_e_mps", "velocity east [m/s]"),
    ("vel_d_mps", "velocity down [m/s] (positive: sinking)"),
    ("roll_rad", "roll angle [rad]"),
    ("pitch_rad", "pitch angle [rad]"),
    ("yaw_rad", "yaw angle [rad]"),
    ("p_radps", "body roll rate, FRD [rad/s]"),
    ("q_radps", "body pitch rate, FRD [rad/s]"),
    ("r_radps", "body yaw rate, FRD [rad/s]"),
    ("agl_m", "height above ground [m] (rangefinder when in range)"),
    ("err_up_m", "hover target's height minus the vehicle's [m] (positive: climb)"),
    ("err_n_m", "hover target north minus the vehicle's position north [m]"),
    ("err_e_m", "hover target east minus the vehicle's position east [m]"),
)

ACTION_LOW = np.array([f[1] for f in ACTION_FIELDS], dtype=np.float64)
ACTION_HIGH = np.array([f[2] for f in ACTION_FIELDS], dtype=np.float64)
_ANGLES = {"roll_rad", "pitch_rad", "yaw_rad"}


def action_space() -> spaces.Box:
    return spaces.Box(
        low=ACTION_LOW.astype(np.float32), high=ACTION_HIGH.astype(np.float32), dtype=np.float32
    )


def observation_space() -> spaces.Box:
    """Unbounded but for the attitude angles (within [-pi, pi])."""
    low = np.full(len(OBSERVATION_FIELDS), -np.inf, dtype=np.float32)
    high = np.full(len(OBSERVATION_FIELDS), np.inf, dtype=np.float32)
    for i, (name, _) in enumerate(OBSERVATION_FIELDS):
        if name in _ANGLES:
            low[i], high[i] = -np.float32(np.pi), np.float32(np.pi)
    return spaces.Box(low=low, high=high, dtype=np.float32)


def checked_action(action) -> tuple[tuple[float, float, float, float], bool]:
    """``action`` as four floats clipped to the action space, and whether it was clipped.

    Raises ValueError for a wrong shape or a non-finite component (NaN/inf are rejected, never
    clipped: there is no meaningful nearest setpoint, and nothing non-finite reaches the sim).
    """
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action must be 4 numbers {_names()}, got {action!r}: {exc}") from None
    if a.shape != (len(ACTION_FIELDS),):
        raise ValueError(f"action must have shape (4,) {_names()}, got shape {a.shape}")
    bad = [ACTION_FIELDS[i][0] for i in range(len(a)) if not math.isfinite(a[i])]
    if bad:
        raise ValueError(
            f"action has non-finite {', '.join(bad)} ({a.tolist()}): NaN/inf actions are "
            "rejected; give finite values (out-of-range ones are clipped to the action space)"
        )
    clipped = np.minimum(np.maximum(a, ACTION_LOW), ACTION_HIGH)
    was_clipped = bool((clipped != a).any())
    r, p, y, t = clipped.tolist()
    return (r, p, y, t), was_clipped


def _names() -> str:
    return "(" + ", ".join(f[0] for f in ACTION_FIELDS) + ")"


def observation(estimate, err_up_m: float, err_n_m: float, err_e_m: float) -> np.ndarray:
    """The observation vector (:data:`OBSERVATION_FIELDS`) of one fly estimate."""
    pos, vel, eul, rates = (
        estimate.pos_ned_m.tolist(), estimate.vel_ned_mps.tolist(),
        estimate.euler_rad.tolist(), estimate.rates_frd_radps.tolist(),
    )  # fmt: skip
    return np.array(
        [*pos, *vel, *eul, *rates, estimate.agl_m, err_up_m, err_n_m, err_e_m], dtype=np.float32
    )
