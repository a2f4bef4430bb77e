"""Small attitude maths (pure functions, floats and tuples; no numpy in the hot path).

Quaternions are (w, x, y, z), rotation body FRD -> local NED; Euler angles are ZYX Tait-Bryan
(roll, pitch, yaw) in radians — the MAVLink conventions of ATTITUDE / ATTITUDE_QUATERNION /
SET_ATTITUDE_TARGET.
"""

from __future__ import annotations

import math

GRAVITY_MPS2 = 9.80665


def euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll * 0.5), math.sin(roll * 0.5)
    cp, sp = math.cos(pitch * 0.5), math.sin(pitch * 0.5)
    cy, sy = math.cos(yaw * 0.5), math.sin(yaw * 0.5)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, s)))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def rotate_body_to_ned(
    q: tuple[float, float, float, float], v: tuple[float, float, float]
) -> tuple[float, float, float]:
    """Rotate a body-frame (FRD) vector into NED with quaternion ``q`` (body -> NED)."""
    w, x, y, z = q
    vx, vy, vz = v
    # v' = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


def tilt_rad(roll: float, pitch: float) -> float:
    """Angle between body down axis and NED down [rad]."""
    c = math.cos(roll) * math.cos(pitch)
    return math.acos(max(-1.0, min(1.0, c)))
