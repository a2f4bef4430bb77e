"""The state estimate the controller sees, built from standard MAVLink messages only.

Sources (all standard common.xml messages, so a real PX4/ArduPilot feeds the same code):

==================  =======================================================================
field               source
==================  =======================================================================
time_s              LOCAL_POSITION_NED.time_boot_ms / 1000 (the clock message: one step each)
pos_ned_m           LOCAL_POSITION_NED x, y, z
vel_ned_mps         LOCAL_POSITION_NED vx, vy, vz
quat_wxyz           the newest of ATTITUDE (roll/pitch/yaw) and ATTITUDE_QUATERNION (q1..q4)
euler_rad           the newest of ATTITUDE and ATTITUDE_QUATERNION -> ZYX Euler
rates_frd_radps     the newest of ATTITUDE and ATTITUDE_QUATERNION rollspeed..yawspeed
accel_ned_mps2      HIGHRES_IMU xacc..zacc (specific force, FRD) rotated to NED + gravity
                    (0 at rest); without HIGHRES_IMU: finite difference of vel_ned_mps
agl_m               DISTANCE_SENSOR (downward, MAV_SENSOR_ROTATION_PITCH_270) when valid —
                    current_distance within [min, max] and the sample younger than
                    ``range_max_age_s`` — times cos(roll) cos(pitch); else -pos_ned_m[2]
landed_state        EXTENDED_SYS_STATE.landed_state (MAV_LANDED_STATE, 0 = unknown)
==================  =======================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..frames import GRAVITY_MPS2, euler_to_quat, quat_to_euler, rotate_body_to_ned
from .connection import mavlink

ROTATION_DOWN = mavlink.MAV_SENSOR_ROTATION_PITCH_270


@dataclass(frozen=True, slots=True)
class Estimate:
    """What a policy sees at one controller step. SI units, local NED / body FRD.

    - ``time_s``: vehicle time [s] of the LOCAL_POSITION_NED sample that triggered this step.
    - ``time_boot_ms``: the same, raw [ms] (echoed in the answering SET_ATTITUDE_TARGET).
    - ``pos_ned_m`` (3,) [m], ``vel_ned_mps`` (3,) [m/s], ``accel_ned_mps2`` (3,) [m/s^2]
      kinematic acceleration (gravity removed: 0 at rest).
    - ``quat_wxyz`` (4,) body FRD -> NED; ``euler_rad`` (3,) roll, pitch, yaw [rad];
      ``rates_frd_radps`` (3,) p, q, r [rad/s].
    - ``agl_m``: height above ground [m]; ``agl_from_range`` True when it came from the
      rangefinder, False when it is -z.
    - ``accel_from_imu``: False when accel is the finite difference of velocity.
    - ``landed_state``: MAV_LANDED_STATE (0 unknown, 1 on ground, 2 in air, 3 takeoff, 4 landing).
    """

    time_s: float
    time_boot_ms: int
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    accel_ned_mps2: np.ndarray
    quat_wxyz: np.ndarray
    euler_rad: np.ndarray
    rates_frd_radps: np.ndarray
    agl_m: float
    agl_from_range: bool
    accel_from_imu: bool
    landed_state: int

    @property
    def alt_m(self) -> float:
        """Height above the local origin, -z [m]."""
        return float(-self.pos_ned_m[2])

    #: CSV column names of :meth:`as_row`, in order.
    FIELDS = (
        "pos_n_m", "pos_e_m", "pos_d_m", "vel_n_mps", "vel_e_mps", "vel_d_mps",
        "acc_n_mps2", "acc_e_mps2", "acc_d_mps2", "roll_rad", "pitch_rad", "yaw_rad",
        "p_radps", "q_radps", "r_radps", "agl_m", "agl_from_range", "landed_state",
    )  # fmt: skip

    def as_row(self) -> list[float]:
        return [
            *self.pos_ned_m.tolist(), *self.vel_ned_mps.tolist(), *self.accel_ned_mps2.tolist(),
            *self.euler_rad.tolist(), *self.rates_frd_radps.tolist(),
            self.agl_m, int(self.agl_from_range), self.landed_state,
        ]  # fmt: skip


_new_estimate = object.__new__
_slot = Estimate.__dict__
_s_time_s, _s_time_boot_ms = _slot["time_s"].__set__, _slot["time_boot_ms"].__set__
_s_pos, _s_vel, _s_acc = (
    _slot["pos_ned_m"].__set__, _slot["vel_ned_mps"].__set__, _slot["accel_ned_mps2"].__set__,
)  # fmt: skip
_s_quat, _s_euler, _s_rates = (
    _slot["quat_wxyz"].__set__, _slot["euler_rad"].__set__, _slot["rates_frd_radps"].__set__,
)  # fmt: skip
_s_agl, _s_from_range = _slot["agl_m"].__set__, _slot["agl_from_range"].__set__
_s_from_imu, _s_landed = _slot["accel_from_imu"].__set__, _slot["landed_state"].__set__
# every field is set in on_local_position (a new field must be added there too)
assert len(fields(Estimate)) == 12


class EstimateBuilder:
    """Keeps the latest of every source message; :meth:`on_local_position` makes an Estimate."""

    #: The message types :meth:`on_typed` reads (besides the clock, LOCAL_POSITION_NED).
    SOURCES = (
        "ATTITUDE_QUATERNION", "ATTITUDE", "HIGHRES_IMU", "DISTANCE_SENSOR", "EXTENDED_SYS_STATE",
    )  # fmt: skip

    def __init__(self, range_max_age_s: float = 0.5) -> None:
        self.range_max_age_s = range_max_age_s
        self._q: tuple[float, float, float, float] | None = None
        self._euler = (0.0, 0.0, 0.0)
        self._rates = (0.0, 0.0, 0.0)
        self._sf_frd: tuple[float, float, float] | None = None
        self._range: tuple[float, float] | None = None  # (distance_m, time_s)
        self.landed_state = 0
        self._prev_vel: tuple[float, float, float, float] | None = None  # (t, vn, ve, vd)
        self._handlers = {
            "ATTITUDE_QUATERNION": self._on_attitude_quaternion,
            "ATTITUDE": self._on_attitude,
            "HIGHRES_IMU": self._on_highres_imu,
            "DISTANCE_SENSOR": self._on_distance_sensor,
            "EXTENDED_SYS_STATE": self._on_extended_sys_state,
        }
        assert tuple(self._handlers) == self.SOURCES

    def on_typed(self, mtype: str, msg) -> None:
        """Feed any non-clock message of type ``mtype`` (``msg.get_type()``; unknown: ignored)."""
        handler = self._handlers.get(mtype)
        if handler is not None:
            handler(msg)

    def _on_attitude_quaternion(self, msg) -> None:
        n = math.sqrt(msg.q1 * msg.q1 + msg.q2 * msg.q2 + msg.q3 * msg.q3 + msg.q4 * msg.q4)
        if n > 0.5 and math.isfinite(n):
            self._q = (msg.q1 / n, msg.q2 / n, msg.q3 / n, msg.q4 / n)
            self._euler = quat_to_euler(*self._q)
            self._rates = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)

    def _on_attitude(self, msg) -> None:
        # Whichever attitude message is newest wins: the autopilot may stream one of them
        # at the control rate and the other slower (our vehicle: ATTITUDE every tick).
        self._euler = (msg.roll, msg.pitch, msg.yaw)
        self._q = euler_to_quat(msg.roll, msg.pitch, msg.yaw)
        self._rates = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)

    def _on_highres_imu(self, msg) -> None:
        self._sf_frd = (msg.xacc, msg.yacc, msg.zacc)

    def _on_distance_sensor(self, msg) -> None:
        if msg.orientation == ROTATION_DOWN:
            d = msg.current_distance
            if msg.min_distance <= d <= msg.max_distance and d > 0:
                self._range = (d * 0.01, msg.time_boot_ms * 1e-3)
            else:
                self._range = None

    def _on_extended_sys_state(self, msg) -> None:
        self.landed_state = int(msg.landed_state)

    def on_local_position(self, msg) -> Estimate:
        """Build the estimate for the step triggered by this LOCAL_POSITION_NED."""
        t_ms = int(msg.time_boot_ms)
        t = t_ms * 1e-3
        vel = (msg.vx, msg.vy, msg.vz)
        q = self._q if self._q is not None else (1.0, 0.0, 0.0, 0.0)
        roll, pitch, _ = self._euler
        if self._sf_frd is not None:
            a = rotate_body_to_ned(q, self._sf_frd)
            acc = (a[0], a[1], a[2] + GRAVITY_MPS2)
            from_imu = True
        else:
            pv = self._prev_vel
            if pv is not None and t > pv[0]:
                dt = t - pv[0]
                acc = ((vel[0] - pv[1]) / dt, (vel[1] - pv[2]) / dt, (vel[2] - pv[3]) / dt)
            else:
                acc = (0.0, 0.0, 0.0)
            from_imu = False
        self._prev_vel = (t, *vel)
        rng = self._range
        if rng is not None and t - rng[1] <= self.range_max_age_s:
            agl = rng[0] * math.cos(roll) * math.cos(pitch)
            from_range = True
        else:
            agl = -msg.z
            from_range = False
        # one array for all six vectors, handed out as disjoint views (one allocation, not six);
        # the frozen dataclass filled through its slot descriptors (its __init__ is 2x slower)
        e = self._euler
        r = self._rates
        buf = np.array(
            (msg.x, msg.y, msg.z, *vel, *acc, *q, e[0], e[1], e[2], r[0], r[1], r[2])
        )  # fmt: skip
        est = _new_estimate(Estimate)
        _s_time_s(est, t)
        _s_time_boot_ms(est, t_ms)
        _s_pos(est, buf[0:3])
        _s_vel(est, buf[3:6])
        _s_acc(est, buf[6:9])
        _s_quat(est, buf[9:13])
        _s_euler(est, buf[13:16])
        _s_rates(est, buf[16:19])
        _s_agl(est, agl)
        _s_from_range(est, from_range)
        _s_from_imu(est, from_imu)
        _s_landed(est, self.landed_state)
        return est
