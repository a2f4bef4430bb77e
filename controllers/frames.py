"""Small attitude maths (pure functions, floats and tuples; no numpy in the hot path).

Quaternions are (w, x, y, z), rotation body FRD -> local NED; Euler angles are ZYX Tait-Bryan
(roll, pitch, yaw) in radians — the MAVLink conventions of ATTITUDE / ATTITUDE_QUATERNION /
SET_ATTITUDE_TARGET. The conversions are the wire's, :mod:`link_protocol.frames` (shared with the
vehicle), under the names ``fly`` has used; :func:`tilt_rad` is fly's own.
"""

from __future__ import annotations

import math

from link_protocol.frames import STANDARD_GRAVITY_MPS2, rotate_body_to_ned
from link_protocol.frames import euler_from_quat as quat_to_euler
from link_protocol.frames import quat_from_euler as euler_to_quat

__all__ = ["GRAVITY_MPS2", "euler_to_quat", "quat_to_euler", "rotate_body_to_ned", "tilt_rad"]

GRAVITY_MPS2 = STANDARD_GRAVITY_MPS2


def tilt_rad(roll: float, pitch: float) -> float:
    """Angle between body down axis and NED down [rad]."""
    c = math.cos(roll) * math.cos(pitch)
    return math.acos(max(-1.0, min(1.0, c)))
