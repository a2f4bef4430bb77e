"""Small pure functions: unit conversions, angles, quaternions (scalar first), frame rotations.

Conventions: body frame FRD, local frame NED, quaternions ``(w, x, y, z)`` rotate body -> NED
(``v_ned = R(q) @ v_body``), Euler angles are ZYX Tait-Bryan (roll, pitch, yaw) as used by
JSBSim, PX4 and MAVLink ATTITUDE. The conversions both ends of the link use are
:mod:`link_protocol.frames` (re-exported here: ``quat_from_euler``, ``euler_from_quat``,
``STANDARD_GRAVITY_MPS2``, the matrix of :func:`quat_to_dcm`); this module adds the simulator's
own (JSBSim's units, geodesy, ground effect) and numpy forms.
"""

from __future__ import annotations

import math

import numpy as np

from link_protocol.frames import (  # noqa: F401 - re-exported
    STANDARD_GRAVITY_MPS2,
    dcm_rows,
    euler_from_quat,
    quat_from_euler,
)

FT_TO_M = 0.3048
M_TO_FT = 1.0 / FT_TO_M
LBF_TO_N = 4.4482216152605
N_TO_LBF = 1.0 / LBF_TO_N
KG_TO_LB = 1.0 / 0.45359237
LB_TO_KG = 0.45359237
#: WGS-84 equatorial radius: metres <-> degrees for the small offsets of sensor/estimate errors
EARTH_RADIUS_M = 6_378_137.0


def ft_to_m(x: float) -> float:
    return x * FT_TO_M


def m_to_ft(x: float) -> float:
    return x * M_TO_FT


def lbf_to_n(x: float) -> float:
    return x * LBF_TO_N


def n_to_lbf(x: float) -> float:
    return x * N_TO_LBF


def offset_lat_lon_deg(
    lat_deg: float, lon_deg: float, d_north_m: float, d_east_m: float
) -> tuple[float, float]:
    """Geodetic position moved by a small horizontal offset [m] (spherical, no pole guard)."""
    lat = lat_deg + math.degrees(d_north_m / EARTH_RADIUS_M)
    lon = lon_deg + math.degrees(d_east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat_deg))))
    return lat, lon


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ZYX Euler angles [rad] -> unit quaternion (w, x, y, z), body -> NED."""
    return np.array(quat_from_euler(roll, pitch, yaw))


def quat_to_euler(q) -> np.ndarray:
    """Unit quaternion (w, x, y, z) -> (roll, pitch, yaw) [rad], yaw in [-pi, pi]."""
    w, x, y, z = (float(c) for c in q)
    return np.array(euler_from_quat(w, x, y, z))


def quat_to_dcm(q) -> np.ndarray:
    """Rotation matrix R (3x3) with v_ned = R @ v_body for the quaternion (w, x, y, z)."""
    return np.array(dcm_rows(q))


def rotate_body_to_ned(q, v_body) -> np.ndarray:
    return quat_to_dcm(q) @ np.asarray(v_body, dtype=float)


def rotate_ned_to_body(q, v_ned) -> np.ndarray:
    return quat_to_dcm(q).T @ np.asarray(v_ned, dtype=float)


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product a * b of (w, x, y, z) quaternions."""
    aw, ax, ay, az = (float(c) for c in a)
    bw, bx, by, bz = (float(c) for c in b)
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def ecef_to_ned_matrix(lat_rad: float, lon_rad: float) -> np.ndarray:
    """Rotation matrix C with d_ned = C @ d_ecef at geodetic latitude/longitude."""
    sl, cl = math.sin(lat_rad), math.cos(lat_rad)
    so, co = math.sin(lon_rad), math.cos(lon_rad)
    return np.array(
        [
            [-sl * co, -sl * so, cl],
            [-so, co, 0.0],
            [-cl * co, -cl * so, -sl],
        ]
    )


def ground_effect_gain(rotor_radius_m: float, height_m: float, max_gain: float = 1.25) -> float:
    """Cheeseman-Bennett T_IGE/T_OGE = 1/(1 - (R/4z)^2), bounded at ``max_gain``."""
    if height_m <= 0.0:
        return max_gain
    r = (rotor_radius_m / (4.0 * height_m)) ** 2
    if r >= 1.0 - 1.0 / max_gain:
        return max_gain
    return 1.0 / (1.0 - r)
