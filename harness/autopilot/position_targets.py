"""Position-type setpoints: SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT,
read the way PX4's MAVLink receiver reads them, into a local-NED
:class:`~harness.autopilot.trajectory.TrajectorySetpoint` for the offboard mode.

- type_mask bits (POSITION_TARGET_TYPEMASK): x 1, y 2, z 4, vx 8, vy 16, vz 32, ax 64, ay 128,
  az 256, force 512, yaw 1024, yaw rate 2048. An ignored field is "not controlled" (NaN); so is
  a NaN or infinite value. Acceleration flagged as force is refused, as PX4 refuses it.
- LOCAL_NED (1): every field as given. BODY_NED (8), and BODY_FRD (12, the frame MAVLink defines
  to replace it): velocity and acceleration rotated from the body by the current attitude (a
  vector with any component ignored is ignored whole; its other ignored components count as 0),
  position ignored (PX4 takes no body-frame positions). Any other frame is refused.
- GLOBAL_INT (5, AMSL altitude), GLOBAL_RELATIVE_ALT_INT (6, above home), GLOBAL_TERRAIN_ALT_INT
  (11, above the ground: the terrain is flat here, at the take-off ground): the position is used
  only with all of x, y, z given; lat/lon become local NED around the current estimate
  (:mod:`harness.autopilot.geo`). Any other frame is refused.
- A target must control every axis (a position, velocity or acceleration on each) with north
  and east in pairs (PX4's position-controller input check). Where PX4 would accept such a
  target and let its controller's failsafe catch it, we drop it: the offboard signal is then
  not refreshed and the offboard-loss failsafe holds the vehicle; either way it never flies
  away. Targets farther from home than the geofence (``GF_MAX_HOR_DIST``/``GF_MAX_VER_DIST``,
  0: off) are dropped too.

Every drop is counted (``position_targets_rejected`` in the commander's stats, and the server's
``setpoints_rejected``) and explained in a STATUSTEXT (once per reason per 5 s of sim time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from harness.autopilot.geo import global_to_local
from harness.autopilot.trajectory import TrajectorySetpoint
from harness.dynamics.state import VehicleState

TM_X, TM_Y, TM_Z = 1, 2, 4
TM_VX, TM_VY, TM_VZ = 8, 16, 32
TM_AX, TM_AY, TM_AZ = 64, 128, 256
TM_FORCE = 512
TM_YAW, TM_YAW_RATE = 1024, 2048
TM_POSITION = TM_X | TM_Y | TM_Z
TM_VELOCITY = TM_VX | TM_VY | TM_VZ
TM_ACCELERATION = TM_AX | TM_AY | TM_AZ

FRAME_LOCAL_NED = 1
FRAME_BODY_NED = 8
FRAME_BODY_FRD = 12
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_GLOBAL_TERRAIN_ALT_INT = 11
LOCAL_FRAMES = frozenset({FRAME_LOCAL_NED, FRAME_BODY_NED, FRAME_BODY_FRD})
GLOBAL_FRAMES = frozenset(
    {FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT_INT}
)
_TEXT_PERIOD_S = 5.0
_NAN = math.nan


@dataclass(frozen=True, slots=True)
class PositionTarget:
    """The content of SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT in SI units: ``x, y`` metres
    (local) or degrees (global: lat_int / 1e7), ``z`` metres (local down, or global altitude
    up), velocities m/s, accelerations m/s^2, yaw rad, yaw rate rad/s."""

    coordinate_frame: int
    type_mask: int
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float
    afx: float
    afy: float
    afz: float
    yaw: float
    yaw_rate: float
    is_global: bool = False
    time_boot_ms: int = 0


def _value(v: float, ignored: bool) -> float:
    return _NAN if ignored or not math.isfinite(v) else float(v)


def _rotate_body(q_wxyz, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """``R(q) v``: body FRD -> NED with the current attitude; NaN components count as 0."""
    w, x, y, z = q_wxyz
    a, b, c = (0.0 if not math.isfinite(u) else u for u in v)
    return (
        (1 - 2 * (y * y + z * z)) * a + 2 * (x * y - w * z) * b + 2 * (x * z + w * y) * c,
        2 * (x * y + w * z) * a + (1 - 2 * (x * x + z * z)) * b + 2 * (y * z - w * x) * c,
        2 * (x * z - w * y) * a + 2 * (y * z + w * x) * b + (1 - 2 * (x * x + y * y)) * c,
    )


def to_local(
    t: PositionTarget,
    state: VehicleState,
    home_ned_m: tuple[float, float, float] | None,
    home_alt_msl_m: float | None,
    ground_alt_msl_m: float | None,
) -> tuple[TrajectorySetpoint | None, str | None]:
    """PX4's reading of ``t`` (module docstring): (setpoint, None) or (None, why refused)."""
    tm = int(t.type_mask)
    frame = int(t.coordinate_frame)
    # (STATUSTEXT holds 50 characters: short names)
    name = "Global target" if t.is_global else "Position target"
    vel = (_value(t.vx, bool(tm & TM_VX)), _value(t.vy, bool(tm & TM_VY)),
           _value(t.vz, bool(tm & TM_VZ)))  # fmt: skip
    acc = (_value(t.afx, bool(tm & TM_AX)), _value(t.afy, bool(tm & TM_AY)),
           _value(t.afz, bool(tm & TM_AZ)))  # fmt: skip
    if t.is_global:
        if frame not in GLOBAL_FRAMES:
            return None, f"{name}: frame {frame} unsupported"
        pos = (_NAN, _NAN, _NAN)
        if not tm & TM_POSITION:
            if home_alt_msl_m is None or ground_alt_msl_m is None:
                return None, f"{name}: no home position yet"
            ref = (float(state.pos_ned_m[0]), float(state.pos_ned_m[1]))
            ne = global_to_local(t.x, t.y, state.lat_deg, state.lon_deg, *ref, state.alt_msl_m)
            if ne is None or not math.isfinite(t.z):
                return None, f"{name}: invalid position"
            alt = t.z
            if frame == FRAME_GLOBAL_RELATIVE_ALT_INT:
                alt += home_alt_msl_m
            elif frame == FRAME_GLOBAL_TERRAIN_ALT_INT:
                alt += ground_alt_msl_m
            # local z of an AMSL altitude: the estimate's own altitude / z pair as reference
            z = float(state.pos_ned_m[2]) + (state.alt_msl_m - alt)
            pos = (ne[0], ne[1], z)
    else:
        if frame not in LOCAL_FRAMES:
            return None, f"{name}: frame {frame} unsupported"
        if frame == FRAME_LOCAL_NED:
            pos = (_value(t.x, bool(tm & TM_X)), _value(t.y, bool(tm & TM_Y)),
                   _value(t.z, bool(tm & TM_Z)))  # fmt: skip
        else:  # body frames: rotate velocity / acceleration, no position
            pos = (_NAN, _NAN, _NAN)
            q = state.quat_wxyz.tolist()
            vel = (_NAN, _NAN, _NAN) if tm & TM_VELOCITY else _rotate_body(q, vel)
            acc = (_NAN, _NAN, _NAN) if tm & TM_ACCELERATION else _rotate_body(q, acc)
    if any(map(math.isfinite, acc)) and tm & TM_FORCE:
        return None, f"{name}: force not supported"
    sp = TrajectorySetpoint(
        pos, vel, acc, _value(t.yaw, bool(tm & TM_YAW)), _value(t.yaw_rate, bool(tm & TM_YAW_RATE))
    )
    if not sp.valid():
        return None, f"{name} invalid: an axis without setpoint"
    return sp, None


class PositionTargetInput:
    """``handle_position_target`` (mixin of :class:`~harness.autopilot.commander.Commander`)."""

    def handle_position_target(self, now_s: float, target: PositionTarget) -> bool:
        """Read, check and store a position-type target (see the module docstring); an
        accepted one refreshes the offboard signal and becomes what OFFBOARD flies."""
        st = self._last_state
        extra = self.stats.extra
        why = None
        sp = None
        if st is None:
            why = "no position estimate yet"
        else:
            why = self.conventions.position_target_refusal(self)
            if why is None:
                home_alt = self.home_geo[2] if self.home_geo is not None else None
                sp, why = self.conventions.read_position_target(
                    target, st, self.home_ned_m, home_alt, self.ground_alt_msl_m
                )
            if sp is not None and why is None:
                why = self._geofence_problem(sp.pos_ned_m)
        if sp is None or why is not None:
            extra["position_targets_rejected"] = extra.get("position_targets_rejected", 0) + 1
            self.stats.setpoints_rejected += 1
            last = self._target_text
            texts = self.conventions.text_target_refusals
            if texts and (why != last[0] or now_s - last[1] >= _TEXT_PERIOD_S):
                self._target_text = (why, now_s)
                self._text(2, str(why))  # MAV_SEVERITY_CRITICAL, as PX4's mavlink_log_critical
            return False
        extra["position_targets_accepted"] = extra.get("position_targets_accepted", 0) + 1
        self.stats.setpoints_accepted += 1
        self.trajectory_target = sp
        self.trajectory_target_s = now_s
        self.last_setpoint_s = now_s
        self._use_trajectory_setpoints(True)
        return True

    def _geofence_problem(self, pos: tuple[float, float, float]) -> str | None:
        """Why a target position lies outside the geofence (GF_MAX_HOR/VER_DIST), or None."""
        p = self.params
        home = self.home_ned_m
        if home is None:
            return None
        hor, ver = p["GF_MAX_HOR_DIST"], p["GF_MAX_VER_DIST"]
        if (
            hor > 0
            and math.isfinite(pos[0])
            and math.hypot(pos[0] - home[0], pos[1] - home[1]) > hor
        ):
            return f"Target outside geofence ({hor:g} m from home)"
        if ver > 0 and math.isfinite(pos[2]) and home[2] - pos[2] > ver:
            return f"Target above geofence ({ver:g} m over home)"
        return None
