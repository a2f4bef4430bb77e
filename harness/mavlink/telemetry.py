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
"""

from __future__ import annotations

import math

from harness.autopilot.commander import Commander
from harness.autopilot.conventions import MODE_FLAG_SAFETY_ARMED
from harness.dynamics.state import VehicleState
from harness.mavlink.wire import Framer, message_type
from harness.sensors.readings import SensorReadings

# message ids
HEARTBEAT = 0
SYS_STATUS = 1
SYSTEM_TIME = 2
PING = 4
GPS_RAW_INT = 24
ATTITUDE = 30
ATTITUDE_QUATERNION = 31
LOCAL_POSITION_NED = 32
GLOBAL_POSITION_INT = 33
MISSION_COUNT = 44
MISSION_ACK = 47
COMMAND_ACK = 77
HIGHRES_IMU = 105
FILE_TRANSFER_PROTOCOL = 110
TIMESYNC = 111
DISTANCE_SENSOR = 132
ALTITUDE = 141
BATTERY_STATUS = 147
AUTOPILOT_VERSION = 148
HOME_POSITION = 242
MESSAGE_INTERVAL = 244
EXTENDED_SYS_STATE = 245
STATUSTEXT = 253
PARAM_VALUE = 22

#: Fixed order of a burst; LOCAL_POSITION_NED is the controller's clock message and goes last.
BURST_ORDER: tuple[int, ...] = (
    HEARTBEAT,
    AUTOPILOT_VERSION,
    SYS_STATUS,
    EXTENDED_SYS_STATE,
    HOME_POSITION,
    SYSTEM_TIME,
    BATTERY_STATUS,
    GPS_RAW_INT,
    GLOBAL_POSITION_INT,
    ALTITUDE,
    DISTANCE_SENSOR,
    HIGHRES_IMU,
    ATTITUDE_QUATERNION,
    ATTITUDE,
    LOCAL_POSITION_NED,
)

EVERY_TICK = 0.0  # interval meaning "every control tick"

#: Default intervals [s] (None = not streamed, only on request).
DEFAULT_INTERVALS_S: dict[int, float | None] = {
    HEARTBEAT: 1.0,
    AUTOPILOT_VERSION: None,
    SYS_STATUS: 1 / 5,
    EXTENDED_SYS_STATE: 1 / 5,
    HOME_POSITION: 1 / 0.5,
    SYSTEM_TIME: 1.0,
    BATTERY_STATUS: 1 / 0.5,
    GPS_RAW_INT: 1 / 5,
    GLOBAL_POSITION_INT: 1 / 10,
    ALTITUDE: 1 / 10,
    DISTANCE_SENSOR: 1 / 10,
    HIGHRES_IMU: EVERY_TICK,
    ATTITUDE_QUATERNION: 1 / 10,
    ATTITUDE: EVERY_TICK,
    LOCAL_POSITION_NED: EVERY_TICK,
}
# Only three streams run at the control rate by default: every message per tick costs the
# vehicle ~5 us to encode and every client ~10-15 us to parse with pymavlink, which is most of
# the lockstep budget. Clients ask for more with SET_MESSAGE_INTERVAL, as with PX4.

# MAV_SYS_STATUS_SENSOR bits
S_GYRO = 1
S_ACCEL = 2
S_MAG = 4
S_BARO = 8
S_GPS = 32
S_LASER = 256
S_RATE_CTRL = 1024
S_ATT_CTRL = 2048
S_YAW_POS = 4096
S_Z_CTRL = 8192
S_XY_CTRL = 16384
S_MOTORS = 32768
S_AHRS = 0x200000
S_BATTERY = 0x2000000
S_PREARM = 0x10000000

# MAV_PROTOCOL_CAPABILITY
CAP_COMMAND_INT = 8
CAP_PARAM_ENCODE_BYTEWISE = 16
CAP_SET_ATTITUDE_TARGET = 64
CAP_MAVLINK2 = 8192
CAPABILITIES = CAP_COMMAND_INT | CAP_PARAM_ENCODE_BYTEWISE | CAP_SET_ATTITUDE_TARGET | CAP_MAVLINK2
#: Reported as PX4 v1.15.0 release (major<<24 | minor<<16 | patch<<8 | FIRMWARE_VERSION_TYPE).
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255

#: SYSTEM_TIME.time_unix_usec at now_s = 0 (fixed, so runs are reproducible): 2024-01-01 UTC.
UNIX_EPOCH_AT_BOOT_US = 1_704_067_200_000_000

_EARTH_MAG_NED_GAUSS = (0.18, 0.01, 0.45)  # roughly Berlin
_SEA_LEVEL_PA = 101325.0


def _u16(v: float) -> int:
    v = int(v)
    return 0 if v < 0 else 65535 if v > 65535 else v


def _i16(v: float) -> int:
    v = int(v)
    return -32768 if v < -32768 else 32767 if v > 32767 else v


def _i32(v: float) -> int:
    v = int(v)
    return -(2**31) if v < -(2**31) else 2**31 - 1 if v > 2**31 - 1 else v


#: The longest interval MESSAGE_INTERVAL can report (its interval_us is an int32), ~35.8 min
MAX_INTERVAL_US = 2**31 - 1

#: MAV_RESULT -> the server's counter of commands answered that way (all but ACCEPTED)
_REFUSED_COUNTERS = {
    1: "commands_temporarily_rejected",
    2: "commands_denied",
    3: "commands_unsupported",
    4: "commands_failed",
}


class StreamScheduler:
    """Per-message intervals on simulation time, plus one-shot requests."""

    def __init__(self, defaults: dict[int, float | None] | None = None) -> None:
        self.defaults = dict(DEFAULT_INTERVALS_S if defaults is None else defaults)
        self.intervals: dict[int, float | None] = dict(self.defaults)
        self._next_due: dict[int, float] = {}
        self._oneshot: set[int] = set()
        self.order = tuple(m for m in BURST_ORDER if m in self.defaults)

    def set_interval_us(self, msg_id: int, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics; False for messages we cannot stream and
        intervals that are not a number in [-1, MAX_INTERVAL_US] (-1 disables, 0 default)."""
        if msg_id not in self.defaults or not (-1.0 <= interval_us <= MAX_INTERVAL_US):
            return False  # (NaN fails the comparison too)
        if interval_us < 0:
            self.intervals[msg_id] = None
        elif interval_us == 0:
            self.intervals[msg_id] = self.defaults[msg_id]
        else:
            self.intervals[msg_id] = interval_us * 1e-6
        self._next_due.pop(msg_id, None)  # due at the next tick
        return True

    def interval_us(self, msg_id: int) -> int:
        """For MESSAGE_INTERVAL: -1 disabled, 0 unsupported, else the interval in us."""
        if msg_id not in self.defaults:
            return 0
        iv = self.intervals[msg_id]
        if iv is None:
            return -1
        return min(max(1, round(iv * 1e6)), MAX_INTERVAL_US)

    def request_once(self, msg_id: int) -> bool:
        if msg_id not in self.defaults:
            return False
        self._oneshot.add(msg_id)
        return True

    def force(self, msg_id: int) -> None:
        """Send ``msg_id`` in the next burst (e.g. HEARTBEAT on arm/mode change)."""
        self._oneshot.add(msg_id)

    def due(self, now_s: float) -> list[int]:
        """Message ids to send at ``now_s``, in burst order (advances the timers)."""
        out = []
        nd = self._next_due
        intervals = self.intervals
        t_lim = now_s + 1e-9
        for m in self.order:
            iv = intervals[m]
            if iv is None:
                continue
            if iv <= 0.0:
                out.append(m)
                continue
            t = nd.get(m)
            if t is None:
                nd[m] = now_s + iv
                out.append(m)
            elif t_lim >= t:
                t += iv
                nd[m] = t if t > now_s else now_s + iv  # fell behind: no catch-up burst
                out.append(m)
        if self._oneshot:
            wanted = set(out) | self._oneshot
            out = [m for m in self.order if m in wanted]
            self._oneshot.clear()
        return out


class TelemetryEncoder:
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
        # battery model (4S LiPo, PX4 SITL-like: drains to 50 % and stays there)
        self.battery_consumed_mah = 0.0
        self.battery_current_a = 0.0
        self._last_batt_t: float | None = None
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
        dt = 0.0 if self._last_batt_t is None else max(0.0, now_s - self._last_batt_t)
        self._last_batt_t = now_s
        if self.commander.armed:
            m = state.motor_cmd_norm
            mean = float(m[0] + m[1] + m[2] + m[3]) * 0.25
            self.battery_current_a = 0.5 + 30.0 * mean**1.5
        else:
            self.battery_current_a = 0.3
        self.battery_consumed_mah += self.battery_current_a * dt / 3.6

    def battery_remaining(self) -> float:
        cap_mah = self.commander.params["SIM_BATT_CAP_AH"] * 1000.0
        return max(0.5, 1.0 - self.battery_consumed_mah / cap_mah)

    def battery_voltage_v(self) -> float:
        rem = self.battery_remaining()
        return 4.0 * (3.5 + 0.7 * rem) - 0.01 * self.battery_current_a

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

    # -- encoders ---------------------------------------------------------------------------
    def _heartbeat(self, now_s, tb_ms, t_us, st):
        c = self.commander
        conv = c.conventions  # PX4 or ArduPilot: autopilot id, mode encoding, base_mode flags
        mode, number = c.mode, c.mode_number
        base = conv.base_mode(mode, number) | (MODE_FLAG_SAFETY_ARMED if c.armed else 0)
        return self.framer.pack(
            self._t[HEARTBEAT],
            conv.custom_mode(mode, number),
            2,
            conv.mav_autopilot,
            base,
            c.system_status,
            3,
        )

    def _autopilot_version(self, now_s, tb_ms, t_us, st):
        zeros8 = (0,) * 8
        return self.framer.pack(
            self._t[AUTOPILOT_VERSION],
            CAPABILITIES,
            self.uid,
            FLIGHT_SW_VERSION,
            0,
            0,
            0,
            0,  # vendor_id
            0,  # product_id
            *zeros8,
            *zeros8,
            *zeros8,
            *((0,) * 18),
        )

    def _sys_status(self, now_s, tb_ms, t_us, st):
        c = self.commander
        present = (
            S_GYRO
            | S_ACCEL
            | S_MAG
            | S_BARO
            | S_GPS
            | S_RATE_CTRL
            | S_ATT_CTRL
            | S_YAW_POS
            | S_Z_CTRL
            | S_XY_CTRL
            | S_MOTORS
            | S_AHRS
            | S_BATTERY
            | S_PREARM
        )
        if self.rangefinder is not None:
            present |= S_LASER
        enabled = present & ~S_MOTORS
        if c.armed:
            enabled |= S_MOTORS
        health = S_MAG | S_RATE_CTRL | S_ATT_CTRL | S_YAW_POS | S_Z_CTRL | S_XY_CTRL | S_MOTORS
        health |= S_AHRS | S_BATTERY
        if self._healthy("imu", now_s):
            health |= S_GYRO | S_ACCEL
        if self._healthy("baro", now_s):
            health |= S_BARO
        if self._healthy("gps", now_s, 2.0) and self.gps.fix_type >= 3:
            health |= S_GPS
        if self.rangefinder is not None and self._healthy("rangefinder", now_s):
            health |= S_LASER
        if c.armable or c.armed:
            health |= S_PREARM
        if c.crashed:
            health &= ~(S_MOTORS | S_PREARM)
        s = self.stats
        errors = s.get("bad_crc", 0) + s.get("malformed", 0) + s.get("garbage_chunks", 0)
        return self.framer.pack(
            self._t[SYS_STATUS],
            present,
            enabled,
            health,
            250,  # load 25 %
            _u16(self.battery_voltage_v() * 1000.0),
            _i16(self.battery_current_a * 100.0),
            0,
            _u16(errors),
            0,
            0,
            0,
            0,
            int(self.battery_remaining() * 100.0),
            0,
            0,
            0,
        )

    def _extended_sys_state(self, now_s, tb_ms, t_us, st):
        # vtol_state UNDEFINED (0) for a plain multicopter, as PX4 sends it
        return self.framer.pack(self._t[EXTENDED_SYS_STATE], 0, self.commander.landed_state)

    def _home_position(self, now_s, tb_ms, t_us, st):
        c = self.commander
        if c.home_geo is None or c.home_ned_m is None:
            return None
        lat, lon, alt = c.home_geo
        x, y, z = c.home_ned_m
        return self.framer.pack(
            self._t[HOME_POSITION],
            _i32(lat * 1e7),
            _i32(lon * 1e7),
            _i32(alt * 1000.0),
            x,
            y,
            z,
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            t_us,
        )

    def _system_time(self, now_s, tb_ms, t_us, st):
        return self.framer.pack(self._t[SYSTEM_TIME], UNIX_EPOCH_AT_BOOT_US + t_us, tb_ms)

    def _battery_status(self, now_s, tb_ms, t_us, st):
        cell_mv = _u16(self.battery_voltage_v() * 250.0)
        cells = (cell_mv, cell_mv, cell_mv, cell_mv) + (65535,) * 6
        return self.framer.pack(
            self._t[BATTERY_STATUS],
            int(self.battery_consumed_mah),
            -1,  # energy consumed unknown
            2500,  # 25 degC
            *cells,
            _i16(self.battery_current_a * 100.0),
            0,  # id
            1,  # MAV_BATTERY_FUNCTION_ALL
            1,  # MAV_BATTERY_TYPE_LIPO
            int(self.battery_remaining() * 100.0),
            0,  # time_remaining unknown
            1,  # MAV_BATTERY_CHARGE_STATE_OK
            0,
            0,
            0,
            0,
            0,  # mode
            0,  # faults
        )

    def _gps_raw_int(self, now_s, tb_ms, t_us, st):
        g = self.gps
        if g is None:
            return None
        vn, ve, _vd = g.vel_ned_mps.tolist()
        speed = math.hypot(vn, ve)
        cog = _u16((math.degrees(math.atan2(ve, vn)) % 360.0) * 100.0) if speed > 0.2 else 65535
        return self.framer.pack(
            self._t[GPS_RAW_INT],
            t_us,
            _i32(g.lat_deg * 1e7),
            _i32(g.lon_deg * 1e7),
            _i32(g.alt_msl_m * 1000.0),
            _u16(g.eph_m * 100.0),
            _u16(g.epv_m * 100.0),
            _u16(speed * 100.0),
            cog,
            int(g.fix_type),
            int(g.satellites_visible),
            _i32(g.alt_msl_m * 1000.0),
            int(g.eph_m * 1000.0),
            int(g.epv_m * 1000.0),
            300,  # vel_acc mm/s
            0,
            0,
        )

    def _global_position_int(self, now_s, tb_ms, t_us, st):
        vn, ve, vd = st.vel_ned_mps.tolist()
        home = self.commander.home_ned_m
        rel = -(float(st.pos_ned_m[2]) - (home[2] if home else 0.0))
        hdg = _u16((math.degrees(float(st.euler_rad[2])) % 360.0) * 100.0) % 36000
        return self.framer.pack(
            self._t[GLOBAL_POSITION_INT],
            tb_ms,
            _i32(st.lat_deg * 1e7),
            _i32(st.lon_deg * 1e7),
            _i32(st.alt_msl_m * 1000.0),
            _i32(rel * 1000.0),
            _i16(vn * 100.0),
            _i16(ve * 100.0),
            _i16(vd * 100.0),
            hdg,
        )

    def _altitude(self, now_s, tb_ms, t_us, st):
        c = self.commander
        z = float(st.pos_ned_m[2])
        ground = c.ground_alt_msl_m if c.ground_alt_msl_m is not None else st.alt_msl_m + z
        home_z = c.home_ned_m[2] if c.home_ned_m else 0.0
        mono = (self.baro.alt_m + ground) if self.baro is not None else st.alt_msl_m
        rf = self.rangefinder
        clearance = rf.distance_m if (rf is not None and rf.valid) else -1.0
        return self.framer.pack(
            self._t[ALTITUDE],
            t_us,
            mono,
            st.alt_msl_m,
            -z,
            home_z - z,
            st.agl_m,
            clearance,
        )

    def _distance_sensor(self, now_s, tb_ms, t_us, st):
        r = self.rangefinder
        if r is None:
            return None
        cur = _u16(r.distance_m * 100.0) if r.valid else _u16(r.max_distance_m * 100.0 + 1)
        return self.framer.pack(
            self._t[DISTANCE_SENSOR],
            tb_ms,
            _u16(r.min_distance_m * 100.0),
            _u16(r.max_distance_m * 100.0),
            cur,
            0,  # MAV_DISTANCE_SENSOR_LASER
            0,
            25,  # MAV_SENSOR_ROTATION_PITCH_270 (down)
            255,  # covariance unknown
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            100 if r.valid else 1,
        )

    def _highres_imu(self, now_s, tb_ms, t_us, st):
        imu = self.imu
        if imu is None:
            return None
        ax, ay, az = imu.accel_frd_mps2.tolist()
        gx, gy, gz = imu.gyro_frd_radps.tolist()
        # earth field rotated into the body: R^T m, R from quat (body -> NED)
        w, x, y, z = st.quat_wxyz.tolist()
        mn, me, md = _EARTH_MAG_NED_GAUSS
        mx = (1 - 2 * (y * y + z * z)) * mn + 2 * (x * y + w * z) * me + 2 * (x * z - w * y) * md
        my = 2 * (x * y - w * z) * mn + (1 - 2 * (x * x + z * z)) * me + 2 * (y * z + w * x) * md
        mz = 2 * (x * z + w * y) * mn + 2 * (y * z - w * x) * me + (1 - 2 * (x * x + y * y)) * md
        b = self.baro
        fields = 0x3F | 0x1C0
        if b is not None:
            pressure_hpa, palt, temp = b.pressure_pa * 0.01, b.alt_m, b.temperature_degc
            fields |= 0x200 | 0x800 | 0x1000
        else:
            pressure_hpa, palt, temp = _SEA_LEVEL_PA * 0.01, 0.0, imu.temperature_degc
        return self.framer.pack(
            self._t[HIGHRES_IMU],
            t_us,
            ax,
            ay,
            az,
            gx,
            gy,
            gz,
            mx,
            my,
            mz,
            pressure_hpa,
            0.0,
            palt,
            temp,
            fields,
            0,
        )

    def _attitude_quaternion(self, now_s, tb_ms, t_us, st):
        w, x, y, z = st.quat_wxyz.tolist()
        p, q, r = st.rates_frd_radps.tolist()
        return self.framer.pack(
            self._t[ATTITUDE_QUATERNION], tb_ms, w, x, y, z, p, q, r, 0.0, 0.0, 0.0, 0.0
        )

    def _attitude(self, now_s, tb_ms, t_us, st):
        roll, pitch, yaw = st.euler_rad.tolist()
        p, q, r = st.rates_frd_radps.tolist()
        return self.framer.pack(self._t[ATTITUDE], tb_ms, roll, pitch, yaw, p, q, r)

    def _local_position_ned(self, now_s, tb_ms, t_us, st):
        x, y, z = st.pos_ned_m.tolist()
        vx, vy, vz = st.vel_ned_mps.tolist()
        return self.framer.pack(self._t[LOCAL_POSITION_NED], tb_ms, x, y, z, vx, vy, vz)

    # -- replies (not streams) --------------------------------------------------------------
    def command_ack(self, command: int, result: int, target_system: int, target_component: int):
        """COMMAND_ACK; every result but ACCEPTED is counted in the server's stats (e.g.
        ``commands_denied``), whichever handler refused the command."""
        refused = _REFUSED_COUNTERS.get(result)
        if refused is not None:
            self.stats[refused] = self.stats.get(refused, 0) + 1
        return self.framer.pack(
            self._t[COMMAND_ACK], command, result, 0, 0, target_system, target_component
        )

    def mission_ack(self, result: int, mission_type: int, target_system: int, target_comp: int):
        """MISSION_ACK (MAV_MISSION_RESULT ``result``); all but ACCEPTED counted as
        ``mission_refused``."""
        if result != 0:
            self.stats["mission_refused"] = self.stats.get("mission_refused", 0) + 1
        return self.framer.pack(
            self._t[MISSION_ACK], target_system, target_comp, result, mission_type
        )

    def mission_count(self, count: int, mission_type: int, target_system: int, target_comp: int):
        return self.framer.pack(
            self._t[MISSION_COUNT], count, target_system, target_comp, mission_type
        )

    def statustext(self, severity: int, text: str) -> bytes:
        raw = text.encode("utf-8", "replace")[:50]
        return self.framer.pack(self._t[STATUSTEXT], severity, raw, 0, 0)

    def param_value(self, name: str, wire_value: float, ptype: int, count: int, index: int):
        return self.framer.pack(
            self._t[PARAM_VALUE], wire_value, count, index, name.encode("ascii"), ptype
        )

    def ping_reply(self, time_usec: int, seq: int, target_system: int, target_component: int):
        return self.framer.pack(self._t[PING], time_usec, seq, target_system, target_component)

    def timesync_reply(self, tc1_ns: int, ts1: int) -> bytes:
        return self.framer.pack(self._t[TIMESYNC], tc1_ns, ts1)

    def message_interval(self, msg_id: int, interval_us: int) -> bytes:
        return self.framer.pack(self._t[MESSAGE_INTERVAL], interval_us, msg_id)

    def ftp_nak(self, req_payload: bytes, target_system: int, target_component: int, err: int):
        """FILE_TRANSFER_PROTOCOL NAK (opcode 129) for the request in ``req_payload``."""
        seq = (req_payload[0] | (req_payload[1] << 8)) if len(req_payload) >= 2 else 0
        session = req_payload[2] if len(req_payload) > 2 else 0
        req_opcode = req_payload[3] if len(req_payload) > 3 else 0
        body = bytearray(251)
        nseq = (seq + 1) & 0xFFFF
        body[0], body[1] = nseq & 0xFF, nseq >> 8
        body[2] = session
        body[3] = 129  # NAK
        body[4] = 1  # size: one error byte
        body[5] = req_opcode
        body[12] = err
        return self.framer.pack(
            self._t[FILE_TRANSFER_PROTOCOL], 0, target_system, target_component, *body
        )
