"""Safety limits enforced by the link layer, whatever the policy does.

Two kinds of enforcement:

- **Command limits** (clamped, counted, first occurrence logged): thrust above ``max_thrust_norm``,
  commanded tilt above ``max_tilt_deg``, non-finite outputs (-> treated as a controller error).
  Clamping rather than landing keeps exploratory learners flying.
- **Flight envelope** (violation -> the session commands LAND, with one clear log line): measured
  tilt above ``abort_tilt_deg``, height above ``ceiling_m``, horizontal distance from the start
  point above ``max_distance_m``.
- **Arming gate**: arm only while EXTENDED_SYS_STATE says ON_GROUND and SYS_STATUS says the
  pre-arm checks pass (see :func:`prearm_ok`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..frames import tilt_rad
from ..policies.base import AttitudeThrust
from .connection import mavlink
from .estimate import Estimate

PREARM_BIT = mavlink.MAV_SYS_STATUS_PREARM_CHECK
# Without a PREARM_CHECK bit (older autopilots), require these sensors healthy instead.
BASIC_SENSORS = mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL


@dataclass(frozen=True, slots=True)
class SafetyLimits:
    """Configurable limits (CLI: ``--max-thrust``, ``--max-tilt-deg``, ``--abort-tilt-deg``,
    ``--ceiling-m``, ``--max-distance-m``)."""

    max_thrust_norm: float = 0.9  # commanded collective thrust is clamped to this [0..1]
    min_thrust_norm: float = 0.0
    max_tilt_deg: float = 30.0  # commanded roll/pitch clamped so that the tilt stays below [deg]
    abort_tilt_deg: float = 50.0  # measured tilt above this -> LAND [deg]
    ceiling_m: float = 10.0  # height above ground (agl) above this -> LAND [m]
    max_distance_m: float = 20.0  # horizontal distance from the local origin above this -> LAND [m]


class SafetyMonitor:
    def __init__(self, limits: SafetyLimits) -> None:
        self.limits = limits
        self.thrust_clamps = 0
        self.tilt_clamps = 0
        self._max_tilt = math.radians(limits.max_tilt_deg)

    def clamp(self, cmd: AttitudeThrust) -> tuple[AttitudeThrust, list[str]]:
        """Clamp a finite command to the command limits; return it and first-time notes."""
        notes = []
        lim = self.limits
        thrust = cmd.thrust_norm
        if thrust > lim.max_thrust_norm or thrust < lim.min_thrust_norm:
            if self.thrust_clamps == 0:
                notes.append(
                    f"SAFETY: thrust {thrust:.3f} clamped to [{lim.min_thrust_norm:g}, "
                    f"{lim.max_thrust_norm:g}] (counted, logged once)"
                )
            self.thrust_clamps += 1
            thrust = min(lim.max_thrust_norm, max(lim.min_thrust_norm, thrust))
        roll, pitch = cmd.roll_rad, cmd.pitch_rad
        tilt = tilt_rad(roll, pitch)
        if tilt > self._max_tilt:
            if self.tilt_clamps == 0:
                notes.append(
                    f"SAFETY: commanded tilt {math.degrees(tilt):.1f} deg scaled to "
                    f"{lim.max_tilt_deg:g} deg (counted, logged once)"
                )
            self.tilt_clamps += 1
            s = self._max_tilt / tilt
            roll, pitch = roll * s, pitch * s
        if notes or thrust != cmd.thrust_norm:
            cmd = AttitudeThrust(roll, pitch, cmd.yaw_rad, thrust)
        return cmd, notes

    def envelope_violation(self, est: Estimate) -> str | None:
        """A LAND-worthy violation of the flight envelope, as a log line, or None."""
        lim = self.limits
        tilt = math.degrees(tilt_rad(float(est.euler_rad[0]), float(est.euler_rad[1])))
        if tilt > lim.abort_tilt_deg:
            return f"SAFETY: tilt {tilt:.1f} deg above limit {lim.abort_tilt_deg:g} deg -> LAND"
        if est.agl_m > lim.ceiling_m:
            return f"SAFETY: height {est.agl_m:.2f} m above ceiling {lim.ceiling_m:g} m -> LAND"
        dist = math.hypot(float(est.pos_ned_m[0]), float(est.pos_ned_m[1]))
        if dist > lim.max_distance_m:
            return (
                f"SAFETY: {dist:.2f} m from the start point, limit {lim.max_distance_m:g} m -> LAND"
            )
        return None


def prearm_ok(sys_status) -> tuple[bool, str]:
    """Health gate from SYS_STATUS: PREARM_CHECK healthy (when reported), else gyro+accel."""
    if sys_status is None:
        return False, "no SYS_STATUS received"
    present = sys_status.onboard_control_sensors_present
    health = sys_status.onboard_control_sensors_health
    if present & PREARM_BIT:
        if health & PREARM_BIT:
            return True, "pre-arm checks pass"
        return False, "pre-arm checks fail (SYS_STATUS PREARM_CHECK unhealthy)"
    if (health & BASIC_SENSORS) == BASIC_SENSORS:
        return True, "gyro and accelerometer healthy (no PREARM_CHECK bit reported)"
    return False, "gyro/accelerometer unhealthy"
