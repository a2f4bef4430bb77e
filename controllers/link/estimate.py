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
from dataclasses import dataclass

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


class EstimateBuilder:
    """Keeps the latest of every source message; :meth:`on_local_position` makes an Estimate."""

    def __init__(self, range_max_age_s: float = 0.5) -> None:
        self.range_max_age_s = range_max_age_s
        self._q: tuple[float, float, float, float] | None = None
        self._euler = (0.0, 0.0, 0.0)
        self._rates = (0.0, 0.0, 0.0)
        self._sf_frd: tuple[float, float, float] | None = None
        self._range: tuple[float, float] | None = None  # (distance_m, time_s)
        self.landed_state = 0
        self._prev_vel: tuple[float, float, float, float] | None = None  # (t, vn, ve, vd)
        self.last: Estimate | None = None

    def on_message(self, msg) -> None:
        """Feed any non-clock message (unknown types are ignored)."""
        t = msg.get_type()
        if t == "ATTITUDE_QUATERNION":
            n = math.sqrt(msg.q1 * msg.q1 + msg.q2 * msg.q2 + msg.q3 * msg.q3 + msg.q4 * msg.q4)
            if n > 0.5 and math.isfinite(n):
                self._q = (msg.q1 / n, msg.q2 / n, msg.q3 / n, msg.q4 / n)
                self._euler = quat_to_euler(*self._q)
                self._rates = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        elif t == "ATTITUDE":
            # Whichever attitude message is newest wins: the autopilot may stream one of them
            # at the control rate and the other slower (our vehicle: ATTITUDE every tick).
            self._euler = (msg.roll, msg.pitch, msg.yaw)
            self._q = euler_to_quat(msg.roll, msg.pitch, msg.yaw)
            self._rates = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        elif t == "HIGHRES_IMU":
            self._sf_frd = (msg.xacc, msg.yacc, msg.zacc)
        elif t == "DISTANCE_SENSOR":
            if msg.orientation == ROTATION_DOWN:
                d = msg.current_distance
                if msg.min_distance <= d <= msg.max_distance and d > 0:
                    self._range = (d * 0.01, msg.time_boot_ms * 1e-3)
                else:
                    self._range = None
        elif t == "EXTENDED_SYS_STATE":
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
        est = Estimate(
            time_s=t,
            time_boot_ms=t_ms,
            pos_ned_m=np.array((msg.x, msg.y, msg.z)),
            vel_ned_mps=np.array(vel),
            accel_ned_mps2=np.array(acc),
            quat_wxyz=np.array(q),
            euler_rad=np.array(self._euler),
            rates_frd_radps=np.array(self._rates),
            agl_m=agl,
            agl_from_range=from_range,
            accel_from_imu=from_imu,
            landed_state=self.landed_state,
        )
        self.last = est
        return est
