"""Global <-> local positions for the autopilot's global targets (SET_POSITION_TARGET_GLOBAL_INT,
DO_REPOSITION, DO_ORBIT, DO_SET_HOME) and the telemetry that reports them in lat/lon.

Conversions are made relative to the vehicle's *current* estimate (its lat/lon and its local NED
position at the same instant), on the WGS-84 ellipsoid's radii of curvature at that latitude:
JSBSim flies a WGS-84 earth, and a spherical radius would misplace a 100 m goto by ~15 cm. Over
the distances a multicopter flies (km), the tangent-plane error stays below a centimetre.
"""

from __future__ import annotations

import math

_WGS84_A_M = 6378137.0
_WGS84_E2 = 6.69437999014e-3
#: the largest horizontal offset we convert (a typo'd latitude must not become a 10^7 m target)
MAX_OFFSET_M = 1.0e6


def radii_m(lat_deg: float, alt_msl_m: float = 0.0) -> tuple[float, float]:
    """(north, east) metres per radian of latitude / longitude at ``lat_deg``."""
    s = math.sin(math.radians(lat_deg))
    w = math.sqrt(1.0 - _WGS84_E2 * s * s)
    meridian = _WGS84_A_M * (1.0 - _WGS84_E2) / (w * w * w)
    normal = _WGS84_A_M / w
    return meridian + alt_msl_m, (normal + alt_msl_m) * math.cos(math.radians(lat_deg))


def valid_lat_lon(lat_deg: float, lon_deg: float) -> bool:
    return (
        math.isfinite(lat_deg)
        and math.isfinite(lon_deg)
        and abs(lat_deg) <= 90.0
        and (abs(lon_deg) <= 180.0)
    )


def global_to_local(
    lat_deg: float,
    lon_deg: float,
    ref_lat_deg: float,
    ref_lon_deg: float,
    ref_north_m: float,
    ref_east_m: float,
    ref_alt_msl_m: float = 0.0,
) -> tuple[float, float] | None:
    """Local (north, east) [m] of ``lat/lon``, given the reference point's lat/lon and local
    position; None for an invalid or absurdly far (> :data:`MAX_OFFSET_M`) point."""
    if not valid_lat_lon(lat_deg, lon_deg):
        return None
    rn, re = radii_m(ref_lat_deg, ref_alt_msl_m)
    dlon = (lon_deg - ref_lon_deg + 180.0) % 360.0 - 180.0
    dn = math.radians(lat_deg - ref_lat_deg) * rn
    de = math.radians(dlon) * re
    if not (abs(dn) <= MAX_OFFSET_M and abs(de) <= MAX_OFFSET_M):
        return None
    return ref_north_m + dn, ref_east_m + de


def local_to_global(
    north_m: float,
    east_m: float,
    ref_lat_deg: float,
    ref_lon_deg: float,
    ref_north_m: float,
    ref_east_m: float,
    ref_alt_msl_m: float = 0.0,
) -> tuple[float, float]:
    """Inverse of :func:`global_to_local`: (lat, lon) [deg] of a local (north, east)."""
    rn, re = radii_m(ref_lat_deg, ref_alt_msl_m)
    lat = ref_lat_deg + math.degrees((north_m - ref_north_m) / rn)
    lon = ref_lon_deg + math.degrees((east_m - ref_east_m) / re) if re > 0 else ref_lon_deg
    return lat, lon
