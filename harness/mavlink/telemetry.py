"""Telemetry: a stream scheduler on simulation time and encoders from VehicleState/SensorReadings.

Rates: per-message intervals on sim time, settable with MAV_CMD_SET_MESSAGE_INTERVAL (interval
-1 disables, 0 restores the default) and one-shot MAV_CMD_REQUEST_MESSAGE. Publication happens once
per control tick, so a stream faster than the tick rate is sent every tick (capped at the tick
rate, 36 Hz by default); slower streams keep their average rate exactly (the next due time advances
by the interval, not from the tick it was sent in).

Defaults follow PX4's "onboard" MAVLink mode, except that ATTITUDE, ATTITUDE_QUATERNION,
HIGHRES_IMU and LOCAL_POSITION_NED go out every control tick (the lockstep clock).

Order within one burst is fixed (:data:`BURST_ORDER`), LOCAL_POSITION_NED last, and every message
of a burst carries the same time_boot_ms / time_usec (derived from ``now_s``).

Estimation: ATTITUDE*, LOCAL_POSITION_NED, GLOBAL_POSITION_INT and HOME_POSITION describe the
ground-truth state (an ideal estimator); HIGHRES_IMU, GPS_RAW_INT, ALTITUDE.altitude_monotonic and
DISTANCE_SENSOR carry the noisy sensor readings.

The encoder is assembled from mixins: :mod:`harness.mavlink.stream_encoders` (one encoder per
streamed message) and :mod:`harness.mavlink.reply_encoders` (replies to requests);
:class:`TelemetryEncoder` keeps the framer, the newest readings, the battery
(:mod:`harness.autopilot.battery`) and :meth:`~TelemetryEncoder.encode`. The scheduler lives
in :mod:`harness.mavlink.stream_scheduler`, the ids in :mod:`harness.mavlink.message_ids`.
Every name this module had before the split is still importable from here. GLOBAL_POSITION_INT
is withheld (PX4) and SYS_STATUS reports the compass and battery unhealthy as the vehicle's
:class:`~harness.autopilot.estimator_status.EstimatorStatus` and battery say.
"""

from __future__ import annotations

from harness.autopilot.battery import BatteryModel
from harness.autopilot.commander import Commander
from harness.autopilot.conventions import MODE_FLAG_SAFETY_ARMED
from harness.autopilot.estimator_status import EstimatorStatus
from harness.dynamics.state import VehicleState
from harness.mavlink.message_ids import (
    ALTITUDE,
    ATTITUDE,
    ATTITUDE_QUATERNION,
    AUTOPILOT_VERSION,
    BATTERY_STATUS,
    COMMAND_ACK,
    DISTANCE_SENSOR,
    EXTENDED_SYS_STATE,
    FILE_TRANSFER_PROTOCOL,
    GLOBAL_POSITION_INT,
    GPS_RAW_INT,
    HEARTBEAT,
    HIGHRES_IMU,
    HOME_POSITION,
    LOCAL_POSITION_NED,
    MESSAGE_INTERVAL,
    MISSION_ACK,
    MISSION_COUNT,
    ORBIT_EXECUTION_STATUS,
    PARAM_VALUE,
    PING,
    POSITION_TARGET_GLOBAL_INT,
    POSITION_TARGET_LOCAL_NED,
    STATUSTEXT,
    SYS_STATUS,
    SYSTEM_TIME,
    TIMESYNC,
    VFR_HUD,
)
from harness.mavlink.nav_stream_encoders import NavStreamEncoders
from harness.mavlink.reply_encoders import _REFUSED_COUNTERS, ReplyEncoders
from harness.mavlink.stream_encoders import (
    _EARTH_MAG_NED_GAUSS,
    _SEA_LEVEL_PA,
    CAP_COMMAND_INT,
    CAP_MAVLINK2,
    CAP_PARAM_ENCODE_BYTEWISE,
    CAP_SET_ATTITUDE_TARGET,
    CAPABILITIES,
    FLIGHT_SW_VERSION,
    S_ACCEL,
    S_AHRS,
    S_ATT_CTRL,
    S_BARO,
    S_BATTERY,
    S_GPS,
    S_GYRO,
    S_LASER,
    S_MAG,
    S_MOTORS,
    S_PREARM,
    S_RATE_CTRL,
    S_XY_CTRL,
    S_YAW_POS,
    S_Z_CTRL,
    UNIX_EPOCH_AT_BOOT_US,
    StreamEncoders,
    _i16,
    _i32,
    _u16,
)
from harness.mavlink.stream_scheduler import (
    BURST_ORDER,
    DEFAULT_INTERVALS_S,
    EVERY_TICK,
    MAX_INTERVAL_US,
    StreamScheduler,
)
from harness.mavlink.wire import Framer, message_type
from harness.sensors.readings import SensorReadings

#: re-exported: every name this module had before the split (the server imports them as tm.*)
__all__ = [
    "ALTITUDE",
    "ATTITUDE",
    "ATTITUDE_QUATERNION",
    "AUTOPILOT_VERSION",
    "BATTERY_STATUS",
    "BURST_ORDER",
    "CAPABILITIES",
    "CAP_COMMAND_INT",
    "CAP_MAVLINK2",
    "CAP_PARAM_ENCODE_BYTEWISE",
    "CAP_SET_ATTITUDE_TARGET",
    "COMMAND_ACK",
    "DEFAULT_INTERVALS_S",
    "DISTANCE_SENSOR",
    "EVERY_TICK",
    "EXTENDED_SYS_STATE",
    "FILE_TRANSFER_PROTOCOL",
    "FLIGHT_SW_VERSION",
    "GLOBAL_POSITION_INT",
    "GPS_RAW_INT",
    "HEARTBEAT",
    "HIGHRES_IMU",
    "HOME_POSITION",
    "LOCAL_POSITION_NED",
    "MAX_INTERVAL_US",
    "MESSAGE_INTERVAL",
    "MISSION_ACK",
    "MISSION_COUNT",
    "MODE_FLAG_SAFETY_ARMED",
    "PARAM_VALUE",
    "PING",
    "STATUSTEXT",
    "SYSTEM_TIME",
    "SYS_STATUS",
    "S_ACCEL",
    "S_AHRS",
    "S_ATT_CTRL",
    "S_BARO",
    "S_BATTERY",
    "S_GPS",
    "S_GYRO",
    "S_LASER",
    "S_MAG",
    "S_MOTORS",
    "S_PREARM",
    "S_RATE_CTRL",
    "S_XY_CTRL",
    "S_YAW_POS",
    "S_Z_CTRL",
    "TIMESYNC",
    "UNIX_EPOCH_AT_BOOT_US",
    "_EARTH_MAG_NED_GAUSS",
    "_REFUSED_COUNTERS",
    "_SEA_LEVEL_PA",
    "Commander",
    "Framer",
    "ReplyEncoders",
    "SensorReadings",
    "StreamEncoders",
    "StreamScheduler",
    "TelemetryEncoder",
    "VehicleState",
    "_i16",
    "_i32",
    "_u16",
    "message_type",
]


class TelemetryEncoder(StreamEncoders, NavStreamEncoders, ReplyEncoders):
    """Encodes the vehicle's messages with a shared :class:`Framer` (same bytes to every link)."""

    def __init__(self, framer: Framer, commander: Commander, server_stats: dict | None = None):
        self.framer = framer
        self.commander = commander
        self.stats = server_stats if server_stats is not None else {}
        self.imu = None
        self.baro = None
        self.gps = None
        self.rangefinder = None
        self._last_seen: dict[str, float] = {}
        #: the battery (harness/autopilot/battery.py; the vehicle hands in the one its
        #: failsafes watch and steps it every tick) and the estimator's validity flags
        self.battery = BatteryModel(commander.params)
        self.estimator_status = EstimatorStatus()
        self.uid = 0x534D505349544C31  # "SMPSITL1"
        self._t = {
            m: message_type(m)
            for m in (
                *BURST_ORDER,
                PING,
                TIMESYNC,
                COMMAND_ACK,
                MISSION_ACK,
                MISSION_COUNT,
                STATUSTEXT,
                PARAM_VALUE,
                MESSAGE_INTERVAL,
                FILE_TRANSFER_PROTOCOL,
            )
        }
        self._encoders = {
            HEARTBEAT: self._heartbeat,
            AUTOPILOT_VERSION: self._autopilot_version,
            SYS_STATUS: self._sys_status,
            EXTENDED_SYS_STATE: self._extended_sys_state,
            HOME_POSITION: self._home_position,
            SYSTEM_TIME: self._system_time,
            BATTERY_STATUS: self._battery_status,
            GPS_RAW_INT: self._gps_raw_int,
            GLOBAL_POSITION_INT: self._global_position_int,
            ALTITUDE: self._altitude,
            VFR_HUD: self._vfr_hud,
            POSITION_TARGET_LOCAL_NED: self._position_target_local_ned,
            POSITION_TARGET_GLOBAL_INT: self._position_target_global_int,
            ORBIT_EXECUTION_STATUS: self._orbit_execution_status,
            DISTANCE_SENSOR: self._distance_sensor,
            HIGHRES_IMU: self._highres_imu,
            ATTITUDE_QUATERNION: self._attitude_quaternion,
            ATTITUDE: self._attitude,
            LOCAL_POSITION_NED: self._local_position_ned,
        }

    # -- inputs -----------------------------------------------------------------------------
    def update_readings(self, now_s: float, readings: SensorReadings | None) -> None:
        """Keep the newest sample of each sensor and when it came."""
        if readings is None:
            return
        for name in ("imu", "baro", "gps", "rangefinder"):
            r = getattr(readings, name)
            if r is not None:
                setattr(self, name, r)
                self._last_seen[name] = now_s

    def _healthy(self, name: str, now_s: float, max_age_s: float = 1.0) -> bool:
        t = self._last_seen.get(name)
        return t is not None and now_s - t <= max_age_s

    def _update_battery(self, now_s: float, state: VehicleState) -> None:
        """Step the battery to ``now_s`` (a no-op when the vehicle already did this tick)."""
        self.battery.update(now_s, self.commander.armed, state.motor_cmd_norm)

    # -- burst ------------------------------------------------------------------------------
    def encode(self, msg_ids: list[int], now_s: float, state: VehicleState) -> list[bytes]:
        """Frames for ``msg_ids`` (in the given order); skips messages without data."""
        tb_ms = int(now_s * 1000.0 + 0.5) & 0xFFFFFFFF
        t_us = int(now_s * 1e6 + 0.5)
        out = []
        if BATTERY_STATUS in msg_ids or SYS_STATUS in msg_ids:
            self._update_battery(now_s, state)
        enc = self._encoders
        for m in msg_ids:
            try:
                frame = enc[m](now_s, tb_ms, t_us, state)
            except (ValueError, OverflowError, TypeError, ArithmeticError) as exc:
                self.stats["encode_errors"] = self.stats.get("encode_errors", 0) + 1
                self.stats["last_encode_error"] = f"{m}: {exc}"
                continue
            if frame is not None:
                out.append(frame)
        return out
