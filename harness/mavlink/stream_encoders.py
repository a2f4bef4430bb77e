"""Encoders of the streamed messages (HEARTBEAT, SYS_STATUS, positions, attitude, sensors,
battery ...) from VehicleState/SensorReadings and the commander, with the SYS_STATUS sensor
bits, the advertised capabilities and the integer clamps they use.

A mixin of :class:`~harness.mavlink.telemetry.TelemetryEncoder` (which holds the framer, the
newest readings and the battery model); split off so that each message's field layout reads in
one place.
"""

from __future__ import annotations

import math

from harness.autopilot.battery import CHARGE_CRITICAL
from harness.autopilot.conventions import MAV_AUTOPILOT_PX4, MODE_FLAG_SAFETY_ARMED
from harness.mavlink.message_ids import (
    ALTITUDE,
    ATTITUDE,
    ATTITUDE_QUATERNION,
    AUTOPILOT_VERSION,
    BATTERY_STATUS,
    DISTANCE_SENSOR,
    EXTENDED_SYS_STATE,
    GLOBAL_POSITION_INT,
    GPS_RAW_INT,
    HEARTBEAT,
    HIGHRES_IMU,
    HOME_POSITION,
    LOCAL_POSITION_NED,
    SYS_STATUS,
    SYSTEM_TIME,
)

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
#: GPS_RAW_INT reports no fix once the receiver was silent this long [s]
GPS_LOST_S = 1.0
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


class StreamEncoders:
    """One encoder per streamed message, ``(now_s, tb_ms, t_us, state) -> frame | None``
    (mixin of :class:`~harness.mavlink.telemetry.TelemetryEncoder`)."""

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
        health = S_RATE_CTRL | S_ATT_CTRL | S_YAW_POS | S_Z_CTRL | S_XY_CTRL | S_MOTORS | S_AHRS
        if self.estimator_status.mag_healthy:
            health |= S_MAG
        if self.battery.level < CHARGE_CRITICAL:
            health |= S_BATTERY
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
            _u16(self.battery.voltage_v() * 1000.0),
            _i16(self.battery.current_a * 100.0),
            0,
            _u16(errors),
            0,
            0,
            0,
            0,
            int(self.battery.remaining() * 100.0),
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
        b = self.battery
        n = min(b.cells, 10)
        cell_mv = _u16(b.voltage_v() * 1000.0 / n)
        cells = (cell_mv,) * n + (65535,) * (10 - n)
        return self.framer.pack(
            self._t[BATTERY_STATUS],
            int(b.consumed_mah),
            -1,  # energy consumed unknown
            2500,  # 25 degC
            *cells,
            _i16(b.current_a * 100.0),
            0,  # id
            1,  # MAV_BATTERY_FUNCTION_ALL
            1,  # MAV_BATTERY_TYPE_LIPO
            int(b.remaining() * 100.0),
            0,  # time_remaining unknown
            b.level,  # MAV_BATTERY_CHARGE_STATE
            0,
            0,
            0,
            0,
            0,  # mode
            0,  # faults
        )

    def _gps_raw_int(self, now_s, tb_ms, t_us, st):
        g = self.gps
        if g is None or not self._healthy("gps", now_s, GPS_LOST_S):
            return self._gps_raw_no_fix(t_us)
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

    def _gps_raw_no_fix(self, t_us):
        """GPS_RAW_INT of a receiver without a fix (GPS failed): fix_type NO_GPS, no
        satellites, position zero, accuracies unknown."""
        return self.framer.pack(
            self._t[GPS_RAW_INT], t_us, 0, 0, 0, 65535, 65535, 0, 65535, 0, 0, 0, 0, 0, 0, 0, 0
        )

    def _global_position_int(self, now_s, tb_ms, t_us, st):
        px4 = self.commander.conventions.mav_autopilot == MAV_AUTOPILOT_PX4
        if not self.estimator_status.global_valid and px4:
            return None  # PX4 publishes no global position without a valid estimate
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
        if not self.estimator_status.mag_healthy:  # compass failed: no mag fields
            mx = my = mz = 0.0
            fields = 0x3F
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
