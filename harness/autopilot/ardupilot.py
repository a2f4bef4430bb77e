"""ArduCopter 4.x conventions for the simulated vehicle (``sitl vehicle --flavor ardupilot``).

What ArduCopter does at the MAVLink level, and what we mirror (checked against ArduCopter's
``mode_guided.cpp``, ``GCS_Mavlink.cpp`` and the developer wiki page "Copter Commands in Guided
Mode"):

- HEARTBEAT autopilot 3 (ARDUPILOTMEGA), type 2; ``custom_mode`` is the plain mode number
  (STABILIZE 0, ACRO 1, ALT_HOLD 2, AUTO 3, GUIDED 4, LOITER 5, RTL 6, LAND 9, POSHOLD 16,
  BRAKE 17, GUIDED_NOGPS 20, SMART_RTL 21, ...; pymavlink's ``mode_mapping_acm``, which MAVProxy
  uses). base_mode = CUSTOM_MODE_ENABLED | STABILIZE | MANUAL_INPUT (| GUIDED in the position
  modes, | SAFETY_ARMED). Boots in STABILIZE.
- Mode changes: MAV_CMD_DO_SET_MODE (param1 base mode with CUSTOM_MODE_ENABLED, param2 the mode
  number) or the SET_MODE message (ArduPilot ACKs it with a COMMAND_ACK whose ``command`` is 11,
  the SET_MODE message id). A refused change or arm answers MAV_RESULT_FAILED (4).
- GUIDED_NOGPS flies SET_ATTITUDE_TARGET. GUID_OPTIONS bit 3 (8, "SetAttitudeTarget interprets
  thrust as thrust") clear (default 0): thrust is a **climb-rate demand**, 0.5 = hold altitude,
  1 = climb at WPNAV_SPEED_UP, 0 = descend at WPNAV_SPEED_DN (cm/s), flown by the vertical
  position controller; bit 3 set: raw thrust 0..1. On the ground a non-positive thrust/climb
  demand keeps the motors at idle.
- No attitude target for GUID_TIMEOUT (3 s default, at least 0.1 s): level attitude at the
  current yaw target, climb rate 0 (a raw-thrust user falls back to the climb-rate controller);
  the mode does not change. The GCS failsafe (FS_GCS_ENABLE, default 0 = off) runs on the
  heartbeat of the GCS system id SYSID_MYGCS (255) after FS_GCS_TIMEOUT: RTL (1, 2, 3, 6) or
  LAND (4, 5, 7).
- Nothing is streamed until asked (SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM; Copter's SRn_
  stream rates default to 0), except HEARTBEAT and STATUSTEXT.
- Pre-arm checks run while disarmed; failures are reported as ``PreArm: <reason>`` STATUSTEXTs
  (first time, then every 30 s, and on every refused arm) and in SYS_STATUS PREARM_CHECK health.
  Here the only failing check is EKF settling: "PreArm: EKF attitude is bad" for the first
  SIM_PREARM_S seconds of sim time (2 s default). ARMING_CHECK = 0 skips the checks, as on the
  real vehicle (``fly`` never touches it).
- Parameter values go on the wire as plain floats (C cast), not PX4's bytewise INT32 encoding.

The internal flight modes are shared with PX4 (GUIDED_NOGPS flies as the attitude-control mode,
LOITER / POSHOLD / BRAKE hold position, RTL and SMART_RTL return and land); GUIDED with its
position/velocity targets, NAV_TAKEOFF, DO_REPOSITION and RTL's settings are in
:mod:`harness.autopilot.ardupilot_guided`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from harness.autopilot import ardupilot_guided as guided
from harness.autopilot.conventions import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MODE_FLAG_CUSTOM,
    MODE_FLAG_GUIDED,
    MODE_FLAG_MANUAL_INPUT,
    MODE_FLAG_STABILIZE,
    AutopilotConventions,
)
from harness.autopilot.modes import FlightMode
from harness.autopilot.params import ParamSpec
from harness.autopilot.params import float_spec as _f
from harness.autopilot.params import int_spec as _i
from harness.autopilot.trajectory import TrajectorySetpoint
from harness.dynamics.state import IDLE_COMMAND, AttitudeMode, InnerLoopCommand, YawMode
from link_protocol.modes import ARDUCOPTER_MODE_NAMES

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.dynamics.state import VehicleState

MAV_RESULT_FAILED = 4
SEV_CRITICAL = 2
SEV_WARNING = 4

#: ArduCopter Mode::Number
STABILIZE = 0
ACRO = 1
ALT_HOLD = 2
AUTO = 3
GUIDED = 4
LOITER = 5
RTL = 6
CIRCLE = 7
LAND = 9
POSHOLD = 16
BRAKE = 17
GUIDED_NOGPS = 20
SMART_RTL = 21

MODE_NAMES: dict[int, str] = ARDUCOPTER_MODE_NAMES

#: Mode numbers we fly -> internal mode.
TO_INTERNAL: dict[int, FlightMode] = {
    STABILIZE: FlightMode.STABILIZED,
    ACRO: FlightMode.ACRO,
    ALT_HOLD: FlightMode.ALTCTL,
    GUIDED: FlightMode.GUIDED,
    LOITER: FlightMode.HOLD,
    RTL: FlightMode.RTL,
    LAND: FlightMode.LAND,
    POSHOLD: FlightMode.HOLD,
    BRAKE: FlightMode.HOLD,
    GUIDED_NOGPS: FlightMode.OFFBOARD,
    SMART_RTL: FlightMode.RTL,
}
#: Internal mode -> the number reported when the GCS did not pick one (e.g. after a failsafe).
CANONICAL: dict[FlightMode, int] = {
    FlightMode.MANUAL: STABILIZE,
    FlightMode.STABILIZED: STABILIZE,
    FlightMode.ACRO: ACRO,
    FlightMode.ALTCTL: ALT_HOLD,
    FlightMode.POSCTL: LOITER,
    FlightMode.HOLD: LOITER,
    FlightMode.LAND: LAND,
    FlightMode.OFFBOARD: GUIDED_NOGPS,
    FlightMode.TAKEOFF: GUIDED,
    FlightMode.RTL: RTL,
    FlightMode.GUIDED: GUIDED,
    FlightMode.ORBIT: CIRCLE,
}
#: Modes with MAV_MODE_FLAG_GUIDED_ENABLED in ArduCopter's base_mode.
_GUIDED_FLAG_MODES = frozenset({AUTO, GUIDED, LOITER, RTL, CIRCLE, POSHOLD, BRAKE, SMART_RTL})

#: GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET thrust is thrust (not a climb rate).
GUID_OPTIONS_THRUST_AS_THRUST = 1 << 3
PREARM_REPORT_PERIOD_S = 30.0

#: SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM groups (MAV_DATA_STREAM) -> message ids we have.
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    1: (105,),  # RAW_SENSORS: HIGHRES_IMU (stands in for RAW_IMU)
    # EXTENDED_STATUS: SYS_STATUS, GPS_RAW_INT, EXTENDED_SYS_STATE, POSITION_TARGET_GLOBAL_INT
    2: (1, 24, 245, 87),
    6: (33, 32),  # POSITION: GLOBAL_POSITION_INT, LOCAL_POSITION_NED
    10: (30,),  # EXTRA1: ATTITUDE
    11: (74,),  # EXTRA2: VFR_HUD
    12: (147, 132, 141, 2),  # EXTRA3: BATTERY_STATUS, DISTANCE_SENSOR, ALTITUDE, SYSTEM_TIME
}
DATA_STREAMS[0] = tuple(m for ids in DATA_STREAMS.values() for m in ids)  # ALL


ARDUPILOT_SPECS: tuple[ParamSpec, ...] = (
    _i("ARMING_CHECK", 1, 0, 0x7FFFFFFF, "Pre-arm checks bitmask (1 = all, 0 = none: unsafe)"),
    _i("GUID_OPTIONS", 0, 0, 0xFFFF,
       "Guided options bitmask; bit 3 (8): SET_ATTITUDE_TARGET thrust is raw thrust 0..1, "
       "else a climb-rate demand (0.5 = hold altitude)"),
    _f("GUID_TIMEOUT", 3.0, 0.1, 5.0,
       "Guided attitude target timeout: then level, climb 0", "s"),
    _i("FS_GCS_ENABLE", 0, 0, 7,
       "GCS failsafe: 0 off, 1/2/3/6 RTL (flown as LAND), 4/5/7 LAND"),
    _f("FS_GCS_TIMEOUT", 5.0, 2.0, 120.0, "GCS heartbeat age that triggers the failsafe", "s"),
    _i("SYSID_MYGCS", 255, 1, 255, "System id of the GCS whose heartbeat the failsafe watches"),
    _f("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0, "Climb rate at thrust 1 (climb-rate mode)", "cm/s"),
    _f("WPNAV_SPEED_DN", 150.0, 10.0, 500.0, "Descent rate at thrust 0 (climb-rate mode)", "cm/s"),
    _f("MOT_THST_HOVER", 0.63, 0.125, 0.6875,
       "Hover throttle (what a GCS or fly reads as the hover feed-forward; the vehicle's own "
       "controller uses MPC_THR_HOVER)"),
    _f("SIM_PREARM_S", 2.0, 0.0, 60.0,
       "Simulated EKF settling: pre-arm checks fail for this long after boot", "s"),
)  # fmt: skip


class ArduCopterConventions(AutopilotConventions):
    """ArduCopter 4.x (see the module docstring)."""

    name = "ArduPilot"
    mav_autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA
    param_bytewise = False
    refused_result = MAV_RESULT_FAILED
    unknown_mode_result = MAV_RESULT_FAILED
    attitude_mode_needs_signal = False
    setpoint_loss_failsafe = False
    streams_by_default = False
    initial_mode = FlightMode.STABILIZED
    data_streams = DATA_STREAMS
    quaternion_tolerance = 1e-3  # Quaternion::is_unit_length; else GUIDED drops the target

    def __init__(self) -> None:
        self._next_prearm_report_s = 0.0
        self._last_prearm: str | None = None
        self._z_target_m: float | None = None  # climb-rate mode: integrated altitude target
        self._z_last_s: float | None = None
        self._gcs_last_s: float | None = None
        self._gcs_failsafe = False

    # -- identity and modes -----------------------------------------------------------------
    def custom_mode(self, mode: FlightMode, number: int | None) -> int:
        if number is not None and (TO_INTERNAL.get(number) == mode or mode == FlightMode.TAKEOFF):
            return number  # (a take-off flies inside the mode it was asked in)
        return CANONICAL[mode]

    def base_mode(self, mode: FlightMode, number: int | None = None) -> int:
        flags = MODE_FLAG_CUSTOM | MODE_FLAG_STABILIZE | MODE_FLAG_MANUAL_INPUT
        if self.custom_mode(mode, number) in _GUIDED_FLAG_MODES:
            flags |= MODE_FLAG_GUIDED
        return flags

    def mode_name(self, mode: FlightMode, number: int | None) -> str:
        n = self.custom_mode(mode, number)
        return MODE_NAMES.get(n, str(n))

    def _mode(self, base_mode: float, number: float) -> tuple[FlightMode | None, int | None, str]:
        if not math.isfinite(number) or not math.isfinite(base_mode):
            return None, None, "?"
        n = int(number)
        return TO_INTERNAL.get(n), n, MODE_NAMES.get(n, str(n))

    def mode_from_do_set_mode(self, p: list[float]) -> tuple[FlightMode | None, int | None, str]:
        return self._mode(p[0], p[1])

    def mode_from_set_mode(
        self, base_mode: int, custom: int
    ) -> tuple[FlightMode | None, int | None, str]:
        return self._mode(float(base_mode), float(custom))

    def command_int_position(self, frame: int, x: int, y: int, z: float) -> tuple[float, ...]:
        """ArduPilot reads COMMAND_INT's x/y as degrees * 1e7 in the global frames only."""
        if frame in (0, 3, 5, 6, 10, 11):
            return x * 1e-7, y * 1e-7, float(z)
        return float(x), float(y), float(z)

    def command_input_problem(self, command_id: int, params: list[float]) -> str | None:
        """ArduPilot's SITL traps floating-point exceptions: a NaN or Inf that it compares or
        converts (an arm's param 2, a location's lat/lon) aborts the whole process. Its own
        clients send 0 in unused params; so we refuse any non-finite one."""
        for i, v in enumerate(params):
            if not math.isfinite(v):
                # one STATUSTEXT (50 characters): the docstring says the rest
                return f"Cmd {command_id} param{i + 1}={v}: not finite, ArduPilot aborts"
        return None

    # -- parameters and streams -------------------------------------------------------------
    def extra_params(self) -> list[ParamSpec]:
        return [*ARDUPILOT_SPECS, *guided.GUIDED_SPECS]

    def default_intervals(self, px4_defaults: dict[int, float | None]) -> dict[int, float | None]:
        out: dict[int, float | None] = {m: None for m in px4_defaults}
        out[0] = 1.0  # HEARTBEAT
        return out

    # -- arming -----------------------------------------------------------------------------
    def prearm_failure(self, now_s: float, commander: Commander) -> str | None:
        p = commander.params
        if p["ARMING_CHECK"] == 0:
            return None
        if now_s < p["SIM_PREARM_S"]:
            return "PreArm: EKF attitude is bad"
        return None

    def arm_denied_text(self, reason: str) -> str:
        return reason if reason.startswith("PreArm:") else "Arm: " + reason

    def periodic_texts(self, now_s: float, commander: Commander) -> list[tuple[int, str]]:
        if commander.armed:
            self._last_prearm = None
            return []
        why = self.prearm_failure(now_s, commander)
        if why is None:
            self._last_prearm = None
            return []
        if why != self._last_prearm or now_s >= self._next_prearm_report_s:
            self._last_prearm = why
            self._next_prearm_report_s = now_s + PREARM_REPORT_PERIOD_S
            return [(SEV_CRITICAL, why)]
        return []

    # -- setpoints --------------------------------------------------------------------------
    def thrust_is_raw(self, params) -> bool:
        return bool(int(params["GUID_OPTIONS"]) & GUID_OPTIONS_THRUST_AS_THRUST)

    def attitude_command(
        self, commander: Commander, now_s: float, state: VehicleState
    ) -> InnerLoopCommand:
        c = commander
        p = c.params
        sp = c._offboard_cmd
        raw = self.thrust_is_raw(p)
        roll, pitch, yaw = sp.roll_rad, sp.pitch_rad, sp.yaw_rad
        thrust = climb = 0.0
        if now_s - c.last_setpoint_s > max(p["GUID_TIMEOUT"], 0.1):
            roll = pitch = 0.0  # level, keep the yaw target, climb 0
            raw = False
        elif raw:
            thrust = sp.thrust_norm
        else:
            t = min(max(sp.thrust_norm, 0.0), 1.0)
            if t > 0.5:
                climb = (t - 0.5) * 2.0 * p["WPNAV_SPEED_UP"] * 0.01
            elif t < 0.5:
                climb = -(0.5 - t) * 2.0 * p["WPNAV_SPEED_DN"] * 0.01
        if sp.attitude_mode is not AttitudeMode.ANGLE:
            roll = pitch = 0.0
        positive = thrust > 0.0 if raw else climb > 0.0
        if c.landed and not positive:
            self._z_target_m = None
            c.position_control.reset()
            return IDLE_COMMAND
        if raw:
            self._z_target_m = None
            return sp
        # climb-rate demand: the vertical position controller tracks an integrated target
        z = float(state.pos_ned_m[2])
        if self._z_target_m is None or self._z_last_s is None:
            self._z_target_m = z
        else:
            dt = min(max(now_s - self._z_last_s, 0.0), 0.1)
            self._z_target_m -= climb * dt
            self._z_target_m = min(max(self._z_target_m, z - 1.0), z + 1.0)  # leash
        self._z_last_s = now_s
        pc = c.position_control
        vertical = TrajectorySetpoint(
            (math.nan, math.nan, self._z_target_m),
            (math.nan, math.nan, -climb),
            (0.0, 0.0, math.nan),
            yaw_rad=yaw,
        )  # fmt: skip: level (no horizontal demand), the vertical loop on the target
        out = pc.update(now_s, state, vertical, pc.default_constraints())
        cos_tilt = max(math.cos(roll) * math.cos(pitch), 0.5)
        thr = min(max(out.thrust_norm / cos_tilt, 0.0), p["MPC_THR_MAX"])
        return InnerLoopCommand(
            roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw, thrust_norm=thr,
            yaw_mode=YawMode.ANGLE, attitude_mode=AttitudeMode.ANGLE,
        )  # fmt: skip

    # -- position control (harness/autopilot/ardupilot_guided.py) ----------------------------
    text_target_refusals = False  # ArduCopter ignores a target outside GUIDED silently

    def nav_command(
        self, commander: Commander, now_s: float, command_id: int, params: list[float], frame
    ) -> int | None:
        return guided.nav_command(commander, now_s, command_id, params, frame)

    def read_position_target(self, target, state, home_ned_m, home_alt_msl_m, ground_alt_msl_m):
        return guided.read_target(target, state, home_ned_m, home_alt_msl_m, ground_alt_msl_m)

    def position_target_refusal(self, commander: Commander) -> str | None:
        return None if commander.mode == FlightMode.GUIDED else "not in GUIDED"

    def task_for(self, commander: Commander):
        return guided.task_for(commander)

    def after_takeoff(self, commander: Commander) -> tuple[FlightMode, int | None]:
        return guided.after_takeoff(commander)

    # -- failsafes --------------------------------------------------------------------------
    def on_heartbeat(self, now_s: float, src_system: int, params) -> None:
        if src_system == int(params["SYSID_MYGCS"]):
            self._gcs_last_s = now_s
            self._gcs_failsafe = False

    def gcs_failsafe(
        self, now_s: float, commander: Commander
    ) -> tuple[FlightMode, int | None] | None:
        p = commander.params
        act = int(p["FS_GCS_ENABLE"])
        if act == 0 or self._gcs_last_s is None or self._gcs_failsafe or commander.landed:
            return None
        if now_s - self._gcs_last_s < p["FS_GCS_TIMEOUT"]:
            return None
        self._gcs_failsafe = True
        return (FlightMode.LAND, LAND) if act in (4, 5, 7) else (FlightMode.RTL, RTL)
