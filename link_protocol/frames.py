"""The attitude conventions of the wire, for both ends of the link: quaternions ``(w, x, y, z)``
rotate body FRD -> local NED (``v_ned = R(q) v_body``), Euler angles are ZYX Tait-Bryan
(roll, pitch, yaw) [rad], as MAVLink's ATTITUDE, ATTITUDE_QUATERNION and SET_ATTITUDE_TARGET, PX4
and JSBSim use them.

Pure float maths on tuples (no numpy: the hot paths of both ends call these per tick, and this
package depends on pymavlink only). The vehicle (:mod:`harness.dynamics.frames`) and ``fly``
(:mod:`controllers.frames`, :mod:`controllers.vision.estimator`) re-export them under their
names and wrap the matrix in ``numpy`` where they need arrays.
"""

from __future__ import annotations

import math

#: standard gravity (PX4's CONSTANTS_ONE_G): specific force <-> acceleration
STANDARD_GRAVITY_MPS2 = 9.80665


def quat_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """ZYX Euler angles [rad] -> unit quaternion (w, x, y, z) as floats (no array: hot paths)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_from_quat(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Unit quaternion components -> (roll, pitch, yaw) [rad] as floats (no array: hot paths)."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(s)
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


def dcm_rows(q) -> tuple[tuple[float, float, float], ...]:
    """The rotation matrix R of ``q`` = (w, x, y, z) as three rows, ``v_ned = R @ v_body``."""
    w, x, y, z = (float(c) for c in q)
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )
