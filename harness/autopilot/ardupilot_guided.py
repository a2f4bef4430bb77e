"""ArduCopter's position-controlled side, as ArduCopter 4.x answers a ground station (its
``mode_guided.cpp``, ``GCS_Mavlink.cpp``, ``mode.cpp`` take-off, ``mode_rtl.cpp``; the wiki page
"Copter Commands in Guided Mode"): GUIDED targets, the navigation commands and the RTL settings.
:class:`~harness.autopilot.ardupilot.ArduCopterConventions` calls in here.

- SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT only in GUIDED (silently ignored otherwise). A
  position, velocity or acceleration is used whole or not at all (any of its three ignore bits
  ignores it). Combinations: position, velocity, acceleration, position + velocity, velocity +
  acceleration, all three; any other stops the vehicle where it is. Frames LOCAL_NED,
  LOCAL_OFFSET_NED (position relative to the vehicle), BODY_NED / BODY_FRD (position offset and
  velocity/acceleration rotated by the heading), BODY_OFFSET_NED; GLOBAL(_INT),
  GLOBAL_RELATIVE_ALT(_INT), GLOBAL_TERRAIN_ALT(_INT). A velocity or acceleration target older
  than GUID_TIMEOUT stops the vehicle (position targets are held). On the ground GUIDED stays
  on the ground until MAV_CMD_NAV_TAKEOFF.
- MAV_CMD_NAV_TAKEOFF: param 7 the altitude above home [m]; MAV_RESULT_FAILED unless armed,
  landed, in a mode with a user take-off (GUIDED, LOITER, POSHOLD; ALT_HOLD with param 3 != 0)
  and higher than now (no STATUSTEXT, as ArduCopter). The vehicle stays in its mode (GUIDED
  holds the take-off point afterwards).
- MAV_CMD_DO_REPOSITION: COMMAND_INT only (COMMAND_LONG is UNSUPPORTED, as ArduCopter); DENIED
  outside GUIDED unless param 2 has MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, and for lat/lon 0/0 or
  an invalid place; switches to GUIDED and flies there.
- MAV_CMD_NAV_LAND, MAV_CMD_NAV_RETURN_TO_LAUNCH: modes LAND (9) and RTL (6).
- MAV_CMD_DO_CHANGE_SPEED: param 2 > 0 sets the speed of GUIDED/RTL legs, else FAILED.
- MAV_CMD_DO_SET_HOME: param 1 = 1 the current position, else param 5/6/7 (AMSL); FAILED when
  not possible. MAV_CMD_DO_ORBIT: UNSUPPORTED (ArduCopter orbits in CIRCLE mode).
- RTL: climb to ``RTL_ALT`` (cm above home; higher already: stay), ``RTL_CONE_SLOPE`` lowers it
  near home, fly home, descend to ``RTL_ALT_FINAL`` (0: land), loiter ``RTL_LOIT_TIME`` (ms),
  land, disarm.

The internal controller keeps its PX4 parameter names (``MPC_*``), as the README says.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from harness.autopilot.flight_modes import OffboardTrajectory, ReturnToLaunch, Takeoff
from harness.autopilot.flight_modes.base import line_limits, position_of
from harness.autopilot.flight_modes.rtl import ReturnSettings
from harness.autopilot.geo import global_to_local
from harness.autopilot.modes import FlightMode
from harness.autopilot.params import ParamSpec
from harness.autopilot.params import float_spec as _f
from harness.autopilot.position_targets import (
    TM_ACCELERATION,
    TM_POSITION,
    TM_VELOCITY,
    TM_YAW,
    TM_YAW_RATE,
    PositionTarget,
)
from harness.autopilot.trajectory import StraightLine, TrajectorySetpoint, finite3

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.dynamics.state import VehicleState

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
# ArduCopter mode numbers used here
ALT_HOLD, GUIDED, LOITER, RTL, LAND, POSHOLD = 2, 4, 5, 6, 9, 16
#: modes with a user take-off that navigates (Mode::has_user_takeoff(true))
_TAKEOFF_MODES = frozenset({GUIDED, LOITER, POSHOLD})
_NAN3 = (math.nan, math.nan, math.nan)
_ZERO3 = (0.0, 0.0, 0.0)

# MAV_FRAME
_LOCAL_NED, _LOCAL_OFFSET_NED, _BODY_NED, _BODY_OFFSET_NED, _BODY_FRD = 1, 7, 8, 9, 12
_LOCAL_FRAMES = frozenset({_LOCAL_NED, _LOCAL_OFFSET_NED, _BODY_NED, _BODY_OFFSET_NED, _BODY_FRD})
_GLOBAL_AMSL, _GLOBAL_REL, _GLOBAL_TERRAIN = (
    frozenset({0, 5}),
    frozenset({3, 6}),
    frozenset({10, 11}),
)


GUIDED_SPECS: tuple[ParamSpec, ...] = (
    _f("RTL_ALT", 1500.0, 30.0, 300000.0, "RTL: return altitude above home", "cm"),
    _f("RTL_ALT_FINAL", 0.0, 0.0, 1000.0, "RTL: final altitude over home (0: land)", "cm"),
    _f("RTL_LOIT_TIME", 5000.0, 0.0, 60000.0, "RTL: loiter over home before landing", "ms"),
    _f("RTL_CONE_SLOPE", 3.0, 0.0, 10.0,
       "RTL: return altitude at most slope x distance from home (0: no cone)"),
)  # fmt: skip


def return_settings(c: Commander) -> ReturnSettings:
    """ArduCopter's order: loiter over home at the return altitude, then land (RTL_ALT_FINAL
    0) or descend to RTL_ALT_FINAL and stay there."""
    p = c.params
    slope = p["RTL_CONE_SLOPE"]
    cone = math.degrees(math.atan(1.0 / slope)) if slope > 0 else 0.0
    ret, final = p["RTL_ALT"] * 0.01, p["RTL_ALT_FINAL"] * 0.01
    if final <= 0:
        return ReturnSettings(ret, ret, p["RTL_LOIT_TIME"] * 0.001, cone)
    return ReturnSettings(ret, final, -1.0, cone)


class GuidedTargets(OffboardTrajectory):
    """ArduCopter GUIDED: the last target, stale velocity targets stop, on the ground it stays
    on the ground (only NAV_TAKEOFF lifts off). A position-only target is flown along a
    jerk-limited straight line at the auto speeds, as ArduCopter shapes its guided position
    targets (its WPNAV speeds and accelerations; ours keep the MPC_* names)."""

    mode = FlightMode.GUIDED

    def __init__(self, timeout_s: float | None = None) -> None:
        super().__init__(timeout_s)
        self.line = StraightLine()

    def activate(self, c: Commander, now_s: float, state: VehicleState) -> None:
        super().activate(c, now_s, state)
        self.line.reset(position_of(state), (0.0, 0.0, 0.0) if c.landed else state.vel_ned_mps)

    def update(self, c: Commander, now_s: float, state: VehicleState) -> TrajectorySetpoint:
        if c.landed:
            self._dt(now_s)
            self.line.reset(position_of(state))
            return TrajectorySetpoint(position_of(state), (0.0, 0.0, 0.0))
        last_t = self._last_t
        sp = super().update(c, now_s, state)
        point = sp is c.trajectory_target and finite3(sp.pos_ned_m) and sp.vel_ned_mps == _ZERO3
        if not point or not all(math.isnan(a) for a in sp.acc_ned_mps2):
            ref = sp.pos_ned_m if finite3(sp.pos_ned_m) else position_of(state)
            self.line.reset(ref, state.vel_ned_mps)  # the line restarts from here when needed
            return sp
        dt = 0.0 if last_t is None else min(max(now_s - last_t, 0.0), 0.1)
        cruise, up, down, acc_xy, acc_z, jerk = line_limits(c)
        out = self.line.step(dt, sp.pos_ned_m, cruise, up, down, acc_xy, acc_z, jerk)
        return TrajectorySetpoint(
            out.pos_ned_m, out.vel_ned_mps, out.acc_ned_mps2, sp.yaw_rad, sp.yaw_rate_radps
        )


def task_for(c: Commander):
    if c.mode == FlightMode.GUIDED:
        return GuidedTargets(timeout_s=max(c.params["GUID_TIMEOUT"], 0.1))
    if c.mode == FlightMode.RTL:
        return ReturnToLaunch(return_settings(c))
    return None


def _rotate_yaw(yaw: float, v: tuple[float, float, float]) -> tuple[float, float, float]:
    cy, sy = math.cos(yaw), math.sin(yaw)
    return cy * v[0] - sy * v[1], sy * v[0] + cy * v[1], v[2]


def read_target(
    t: PositionTarget,
    state: VehicleState,
    home_ned_m: tuple[float, float, float] | None,
    home_alt_msl_m: float | None,
    ground_alt_msl_m: float | None,
) -> tuple[TrajectorySetpoint | None, str | None]:
    """ArduCopter's reading of a SET_POSITION_TARGET_* (module docstring)."""
    tm, frame = int(t.type_mask), int(t.coordinate_frame)
    use_pos, use_vel, use_acc = not tm & TM_POSITION, not tm & TM_VELOCITY, not tm & TM_ACCELERATION
    vel = (t.vx, t.vy, t.vz) if use_vel else _NAN3
    acc = (t.afx, t.afy, t.afz) if use_acc else _NAN3
    values = (*(vel if use_vel else ()), *(acc if use_acc else ()))
    if not all(map(math.isfinite, values)):
        return None, "non-finite target"
    here = tuple(float(v) for v in state.pos_ned_m)
    yaw_now = float(state.euler_rad[2])
    pos = _NAN3
    if t.is_global:
        if use_pos:
            if home_alt_msl_m is None or ground_alt_msl_m is None:
                return None, "no home"
            ne = global_to_local(t.x, t.y, state.lat_deg, state.lon_deg, *here[:2], state.alt_msl_m)
            if ne is None or not math.isfinite(t.z):
                return None, "invalid location"
            if frame in _GLOBAL_AMSL:
                alt = t.z
            elif frame in _GLOBAL_REL:
                alt = t.z + home_alt_msl_m
            elif frame in _GLOBAL_TERRAIN:
                alt = t.z + ground_alt_msl_m
            else:
                return None, f"frame {frame}"
            pos = (ne[0], ne[1], here[2] + (state.alt_msl_m - alt))
    else:
        if frame not in _LOCAL_FRAMES:
            return None, f"frame {frame}"
        body = frame in (_BODY_NED, _BODY_OFFSET_NED, _BODY_FRD)
        if use_pos:
            if not all(map(math.isfinite, (t.x, t.y, t.z))):
                return None, "non-finite target"
            pos = (t.x, t.y, t.z)
            if body:
                pos = _rotate_yaw(yaw_now, pos)
            if frame != _LOCAL_NED:
                pos = (pos[0] + here[0], pos[1] + here[1], pos[2] + here[2])
        if body and use_vel:
            vel = _rotate_yaw(yaw_now, vel)
        if body and use_acc:
            acc = _rotate_yaw(yaw_now, acc)
    combo = (use_pos, use_vel, use_acc)
    if combo not in {
        (True, False, False), (False, True, False), (False, False, True), (True, True, False),
        (False, True, True), (True, True, True),
    }:  # fmt: skip
        # ArduCopter: an unsupported combination stops the vehicle where it is
        return TrajectorySetpoint(here, (0.0, 0.0, 0.0)), None
    yaw = t.yaw if not tm & TM_YAW and math.isfinite(t.yaw) else math.nan
    yaw_rate = t.yaw_rate if not tm & TM_YAW_RATE and math.isfinite(t.yaw_rate) else math.nan
    if use_pos and not use_vel:
        vel = (0.0, 0.0, 0.0)  # a position target: arrive and stop there
    return TrajectorySetpoint(pos, vel, acc, yaw, yaw_rate), None


def _takeoff(c: Commander, p: list[float]) -> int:
    number = c.mode_number if c.mode_number is not None else c.conventions.custom_mode(c.mode, None)
    navigate = not (math.isfinite(p[2]) and p[2] != 0)
    allowed = number in _TAKEOFF_MODES or (number == ALT_HOLD and not navigate)
    home_z = c.home_ned_m[2] if c.home_ned_m is not None else 0.0
    st = c._last_state
    alt = p[6] if math.isfinite(p[6]) else 0.0
    height_now = home_z - float(st.pos_ned_m[2]) if st is not None else 0.0
    if not c.armed or not c.landed or not allowed or alt <= height_now or c.crashed:
        return MAV_RESULT_FAILED
    c._set_mode(FlightMode.TAKEOFF, number=number)
    c.task = Takeoff(home_z - alt)
    return MAV_RESULT_ACCEPTED


def after_takeoff(c: Commander) -> tuple[FlightMode, int | None]:
    """The mode the take-off was asked in; GUIDED forgets targets from before the take-off
    (ArduCopter restarts its position controller at the take-off point)."""
    c.trajectory_target = c.trajectory_target_s = None
    number = c.mode_number
    if number == GUIDED or number is None:
        return FlightMode.GUIDED, GUIDED
    if number == ALT_HOLD:
        return FlightMode.ALTCTL, ALT_HOLD
    return FlightMode.HOLD, number


def _reposition(c: Commander, p: list[float], frame) -> int:
    if frame is None:
        return MAV_RESULT_UNSUPPORTED  # ArduCopter takes DO_REPOSITION as COMMAND_INT only
    change_mode = math.isfinite(p[1]) and int(p[1]) & 1
    if c.mode != FlightMode.GUIDED and not change_mode:
        return MAV_RESULT_DENIED
    lat, lon, alt = p[4], p[5], p[6]
    if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0 and lon == 0):
        return MAV_RESULT_DENIED
    st = c._last_state
    if st is None or c.home_geo is None or c.ground_alt_msl_m is None:
        return MAV_RESULT_FAILED
    if not math.isfinite(alt):
        alt_msl = st.alt_msl_m
    elif frame in _GLOBAL_REL:
        alt_msl = alt + c.home_geo[2]
    elif frame in _GLOBAL_TERRAIN:
        alt_msl = alt + c.ground_alt_msl_m
    else:
        alt_msl = alt
    target = c.local_of_global(lat, lon, alt_msl)
    if target is None or c._geofence_problem(target) is not None:
        return MAV_RESULT_DENIED
    if c.mode != FlightMode.GUIDED:
        if c.crashed or not c.armed:
            return MAV_RESULT_FAILED
        c._set_mode(FlightMode.GUIDED, number=GUIDED)
    c.trajectory_target = TrajectorySetpoint(target, (0.0, 0.0, 0.0))
    c.trajectory_target_s = c._now_s
    c.task = None
    c._need_target = True
    return MAV_RESULT_ACCEPTED


def nav_command(c: Commander, now_s: float, command_id: int, p: list[float], frame) -> int | None:
    """ArduCopter's answer to a navigation command (module docstring); None: not one of them."""
    if command_id == 22:
        return _takeoff(c, p)
    if command_id == 192:
        return _reposition(c, p, frame)
    if command_id in (20, 21):  # RETURN_TO_LAUNCH, LAND: the mode change ArduCopter makes
        mode, number = (FlightMode.RTL, RTL) if command_id == 20 else (FlightMode.LAND, LAND)
        if c.crashed and c.armed:
            return MAV_RESULT_FAILED
        c._set_mode(mode, number=number)
        return MAV_RESULT_ACCEPTED
    if command_id == 178:  # DO_CHANGE_SPEED
        if not (math.isfinite(p[1]) and p[1] > 0):
            return MAV_RESULT_FAILED
        c.cruise_speed_mps = p[1]
        return MAV_RESULT_ACCEPTED
    if command_id == 34:  # DO_ORBIT: Copter has CIRCLE mode instead
        return MAV_RESULT_UNSUPPORTED
    if command_id == 179:  # DO_SET_HOME: the PX4 reading, FAILED instead of DENIED
        result = c._cmd_set_home(p)
        return MAV_RESULT_FAILED if result != MAV_RESULT_ACCEPTED else result
    return None
