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

# the bounds as the float32 Box holds them, so that clipping and the space agree exactly
ACTION_LOW = np.array([f[1] for f in ACTION_FIELDS], dtype=np.float32).astype(np.float64)
ACTION_HIGH = np.array([f[2] for f in ACTION_FIELDS], dtype=np.float32).astype(np.float64)
_BOUNDS = tuple(zip(ACTION_LOW.tolist(), ACTION_HIGH.tolist(), strict=True))
_ACTION_NAMES = tuple(f[0] for f in ACTION_FIELDS)
_ANGLES = {"roll_rad", "pitch_rad", "yaw_rad"}


def action_space() -> spaces.Box:
    low, high = ACTION_LOW.astype(np.float32), ACTION_HIGH.astype(np.float32)  # exact
    return spaces.Box(low=low, high=high, dtype=np.float32)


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
    Plain floats, no array maths: this runs once per step.
    """
    if isinstance(action, np.ndarray):
        if action.shape != (len(ACTION_FIELDS),):
            raise ValueError(f"action must have shape (4,) {_names()}, got shape {action.shape}")
        values = action.tolist()
    else:
        try:
            values = list(action)
        except TypeError:
            raise ValueError(f"action must be 4 numbers {_names()}, got {action!r}") from None
        if len(values) != len(ACTION_FIELDS):
            raise ValueError(
                f"action must have shape (4,) {_names()}, got shape {np.shape(action)}"
            )
    try:
        values = [float(v) for v in values]
    except (TypeError, ValueError):
        raise ValueError(f"action must be 4 numbers {_names()}, got {action!r}") from None
    isfinite = math.isfinite
    if not all(isfinite(v) for v in values):
        bad = [n for n, v in zip(_ACTION_NAMES, values, strict=True) if not isfinite(v)]
        raise ValueError(
            f"action has non-finite {', '.join(bad)} ({values}): NaN/inf actions are "
            "rejected; give finite values (out-of-range ones are clipped to the action space)"
        )
    clipped = [lo if v < lo else hi if v > hi else v
               for v, (lo, hi) in zip(values, _BOUNDS, strict=True)]  # fmt: skip
    r, p, y, t = clipped
    return (r, p, y, t), clipped != values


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
