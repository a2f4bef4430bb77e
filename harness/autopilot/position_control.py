"""The multicopter position controller every position-controlled mode flies with (PX4's
``mc_pos_control`` structure; ArduCopter's AC_PosControl has the same cascade).

Per tick, from a mode's :class:`~harness.autopilot.trajectory.TrajectorySetpoint` and the
autopilot's estimate:

1. position -> velocity: ``v_sp = v_ff + MPC_XY_P / MPC_Z_P * (p_sp - p)``; the horizontal speed
   is limited giving the position term priority over the feed-forward (PX4 ``constrainXY``),
   the vertical one to the mode's climb / descent limits;
2. velocity -> acceleration: PID (``MPC_XY_VEL_P/I/D_ACC``, ``MPC_Z_VEL_P/I/D_ACC``; D on the
   measured acceleration less the feed-forward one) plus the acceleration feed-forward;
3. acceleration -> thrust vector: the vertical specific force ``g - a_down`` bounded by the
   thrust range, the horizontal part bounded by the tilt limit and the thrust left over; tracking
   anti-windup on the horizontal integrator (PX4's ``2 / P`` gain), conditional on the vertical;
4. thrust vector -> roll/pitch about the *current* heading (the JSBSim inner loop tracks Euler
   roll/pitch) and collective through the airframe's thrust model.

Thrust model (our airframe, ``aircraft/README.md``): no lift below the dead band
``MPC_THR_MIN``, ``MPC_THR_HOVER`` hovers, lift proportional to ``thrust - MPC_THR_MIN`` in
between, so a specific force ``f`` [m/s^2] needs ``MPC_THR_MIN + (MPC_THR_HOVER - MPC_THR_MIN) f /
g``. The vertical velocity integrator corrects a wrong hover value online
(:attr:`PositionControl.hover_thrust_estimate`; ``MPC_USE_HTE = 0`` freezes it).

Landed: PX4's take-off gate. While the land detector says landed and the setpoint does not ask to
climb, the output is idle (props below the dead band); once it asks, the climb rate is limited to
``MPC_TKO_SPEED`` and the tilt to ``MPC_TILTMAX_LND`` until the vehicle is in the air.

Everything runs on simulation time; the controller holds no randomness: same inputs, same output.
"""

from __future__ import annotations

import math

from harness.autopilot.params import ParameterTable
from harness.autopilot.trajectory import Constraints, TrajectorySetpoint
from harness.dynamics.state import (
    IDLE_COMMAND,
    AttitudeMode,
    InnerLoopCommand,
    VehicleState,
    YawMode,
)

G = 9.80665
_NAN = math.nan
#: the lowest vertical specific force commanded in flight (keeps attitude authority) [m/s^2]
_F_MIN = 0.1 * G
#: bound of the vertical integrator (hover correction) [m/s^2]
_I_Z_MAX = 3.0


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def constrain_xy(
    v0: tuple[float, float], v1: tuple[float, float], vmax: float
) -> tuple[float, float]:
    """``v0 + v1`` limited to ``vmax``, keeping ``v0`` (the position correction) whole as long
    as it fits and cutting the feed-forward ``v1`` first (PX4 ``ControlMath::constrainXY``)."""
    sx, sy = v0[0] + v1[0], v0[1] + v1[1]
    if math.hypot(sx, sy) <= vmax:
        return sx, sy
    n0 = math.hypot(v0[0], v0[1])
    if n0 >= vmax:
        return (v0[0] * vmax / n0, v0[1] * vmax / n0) if n0 > 0 else (0.0, 0.0)
    # |v0 + s v1| = vmax for the s in [0, 1] that keeps the most feed-forward
    a = v1[0] * v1[0] + v1[1] * v1[1]
    b = 2.0 * (v0[0] * v1[0] + v0[1] * v1[1])
    c = n0 * n0 - vmax * vmax
    s = (-b + math.sqrt(max(b * b - 4.0 * a * c, 0.0))) / (2.0 * a) if a > 0 else 0.0
    return v0[0] + s * v1[0], v0[1] + s * v1[1]


class PositionControl:
    """Cascaded position/velocity/acceleration controller (see the module docstring)."""

    def __init__(self, params: ParameterTable) -> None:
        self.params = params
        #: velocity-error integrals as NED accelerations [m/s^2]; [2] is the hover correction
        self._i_acc = [0.0, 0.0, 0.0]
        self._last_t: float | None = None
        self._yaw_cmd: float | None = None
        #: what was flown last tick (POSITION_TARGET_LOCAL_NED): position, velocity after the
        #: position loop and limits, acceleration, yaw, yaw rate; None before the first tick
        self.last_setpoint: TrajectorySetpoint | None = None

    # -- state --------------------------------------------------------------------------------
    def reset(self) -> None:
        """Start afresh at the next update (no integration over the gap); integrators kept."""
        self._last_t = None
        self._yaw_cmd = None
        self.last_setpoint = None

    def reset_integrator(self) -> None:
        self._i_acc = [0.0, 0.0, 0.0]

    @property
    def hover_thrust_estimate(self) -> float:
        p = self.params
        thr_min = p["MPC_THR_MIN"]
        return thr_min + (p["MPC_THR_HOVER"] - thr_min) * (G - self._i_acc[2]) / G

    def default_constraints(self, auto: bool = False) -> Constraints:
        """The cascade's limits: ``MPC_XY_VEL_MAX``, ``MPC_Z_VEL_MAX_UP/DN``,
        ``MPC_TILTMAX_AIR``; ``auto`` adds the yaw-rate limit ``MPC_YAWRAUTO_MAX`` (the auto
        modes' own speeds are their trajectories', :func:`~.flight_modes.base.line_limits`)."""
        p = self.params
        return Constraints(
            p["MPC_XY_VEL_MAX"],
            p["MPC_Z_VEL_MAX_UP"],
            p["MPC_Z_VEL_MAX_DN"],
            math.radians(p["MPC_TILTMAX_AIR"]),
            math.radians(p["MPC_YAWRAUTO_MAX"]) if auto else math.inf,
        )

    @staticmethod
    def wants_climb(sp: TrajectorySetpoint, state: VehicleState) -> bool:
        """The take-off request: a position setpoint 0.2 m above, or a climb demanded."""
        z = float(state.pos_ned_m[2])
        return (
            (math.isfinite(sp.pos_ned_m[2]) and sp.pos_ned_m[2] < z - 0.2)
            or (math.isfinite(sp.vel_ned_mps[2]) and sp.vel_ned_mps[2] < -0.1)
            or (math.isfinite(sp.acc_ned_mps2[2]) and sp.acc_ned_mps2[2] < -0.5)
        )

    # -- the cascade --------------------------------------------------------------------------
    def update(
        self,
        now_s: float,
        state: VehicleState,
        sp: TrajectorySetpoint,
        constraints: Constraints,
        landed: bool = False,
        yaw_hold_rad: float | None = None,
    ) -> InnerLoopCommand:
        """One control step; ``yaw_hold_rad``: the yaw to keep when ``sp`` leaves yaw free."""
        p = self.params
        dt = 0.0 if self._last_t is None else _clamp(now_s - self._last_t, 0.0, 0.1)
        self._last_t = now_s
        yaw_now = float(state.euler_rad[2])
        if landed:
            if not self.wants_climb(sp, state):
                self._i_acc[0] = self._i_acc[1] = 0.0
                self._last_t = None
                self._yaw_cmd = None
                self.last_setpoint = sp
                return IDLE_COMMAND
            constraints = Constraints(
                constraints.speed_xy_mps,
                min(constraints.speed_up_mps, p["MPC_TKO_SPEED"]),
                constraints.speed_down_mps,
                min(constraints.tilt_rad, math.radians(p["MPC_TILTMAX_LND"])),
                constraints.yaw_rate_radps,
            )
        pos = state.pos_ned_m.tolist()
        vel = state.vel_ned_mps.tolist()
        acc_meas = state.accel_ned_mps2.tolist()
        fin = math.isfinite

        # 1. position -> velocity
        kp = (p["MPC_XY_P"], p["MPC_XY_P"], p["MPC_Z_P"])
        vp = [
            kp[i] * (sp.pos_ned_m[i] - pos[i]) if fin(sp.pos_ned_m[i]) else _NAN for i in range(3)
        ]
        vff = sp.vel_ned_mps
        v_sp = [
            (vff[i] + vp[i] if fin(vp[i]) else vff[i]) if fin(vff[i]) else vp[i] for i in range(3)
        ]
        if fin(v_sp[0]) and fin(v_sp[1]):
            v0 = (vp[0], vp[1]) if fin(vp[0]) and fin(vp[1]) else (0.0, 0.0)
            v_sp[0], v_sp[1] = constrain_xy(
                v0, (v_sp[0] - v0[0], v_sp[1] - v0[1]), constraints.speed_xy_mps
            )
        if fin(v_sp[2]):
            v_sp[2] = _clamp(v_sp[2], -constraints.speed_up_mps, constraints.speed_down_mps)

        # 2. velocity -> acceleration (PID, D on the measured acceleration)
        kv = (p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_P_ACC"], p["MPC_Z_VEL_P_ACC"])
        kd = (p["MPC_XY_VEL_D_ACC"], p["MPC_XY_VEL_D_ACC"], p["MPC_Z_VEL_D_ACC"])
        err = [v_sp[i] - vel[i] if fin(v_sp[i]) else _NAN for i in range(3)]
        a_sp = list(sp.acc_ned_mps2)
        for i in range(3):
            if fin(err[i]):
                # D damps the acceleration the feed-forward does not ask for (a steady orbit's
                # centripetal acceleration is not damped away)
                a_ff = sp.acc_ned_mps2[i] if fin(sp.acc_ned_mps2[i]) else 0.0
                a_v = kv[i] * err[i] + self._i_acc[i] - kd[i] * (acc_meas[i] - a_ff)
                a_sp[i] = a_sp[i] + a_v if fin(a_sp[i]) else a_v
            elif not fin(a_sp[i]):
                a_sp[i] = 0.0  # nothing asked on this axis (an invalid setpoint): level, hover

        # 3. acceleration -> thrust vector, with the limits and the anti-windup they imply
        thr_min, hover, thr_max = p["MPC_THR_MIN"], p["MPC_THR_HOVER"], p["MPC_THR_MAX"]
        f_max = max(G * (thr_max - thr_min) / max(hover - thr_min, 1e-3), _F_MIN)
        f_z = G - a_sp[2]
        sat_low, sat_high = f_z < _F_MIN, f_z > f_max
        f_z = _clamp(f_z, _F_MIN, f_max)
        a_n, a_e = a_sp[0], a_sp[1]
        a_h = math.hypot(a_n, a_e)
        a_h_max = min(
            f_z * math.tan(constraints.tilt_rad), math.sqrt(max(f_max * f_max - f_z * f_z, 0.0))
        )
        if a_h > a_h_max:
            s = a_h_max / a_h
            sat_n, sat_e = a_n * s, a_e * s
        else:
            sat_n, sat_e = a_n, a_e

        # integrators (sim time): horizontal with tracking anti-windup, vertical conditional
        if dt > 0.0:
            ki = p["MPC_XY_VEL_I_ACC"]
            arw = 2.0 / kv[0]
            i_h_max = G * math.tan(constraints.tilt_rad)
            for i, (unsat, sat) in ((0, (a_n, sat_n)), (1, (a_e, sat_e))):
                if fin(err[i]):
                    self._i_acc[i] += ki * (err[i] - arw * (unsat - sat)) * dt
                    self._i_acc[i] = _clamp(self._i_acc[i], -i_h_max, i_h_max)
            ez = err[2]
            if (
                fin(ez)
                and p["MPC_USE_HTE"] >= 1
                and abs(ez) < 1.0
                and not (sat_low and ez > 0.0)
                and not (sat_high and ez < 0.0)
            ):
                self._i_acc[2] = _clamp(
                    self._i_acc[2] + p["MPC_Z_VEL_I_ACC"] * ez * dt, -_I_Z_MAX, _I_Z_MAX
                )

        # 4. thrust vector -> Euler roll/pitch about the current heading, collective
        f = math.sqrt(f_z * f_z + sat_n * sat_n + sat_e * sat_e)
        cy, sy = math.cos(yaw_now), math.sin(yaw_now)
        bx, by, bz = -sat_n / f, -sat_e / f, f_z / f  # body z axis (down) in NED
        zx, zy = cy * bx + sy * by, -sy * bx + cy * by
        roll = math.atan2(-zy, math.sqrt(zx * zx + bz * bz))
        pitch = math.atan2(zx, bz)
        thrust = _clamp(thr_min + (hover - thr_min) * f / G, 0.0, thr_max)

        # yaw: an angle (rate-limited towards it), or a rate, or hold
        yaw_sp, yaw_rate_sp = sp.yaw_rad, sp.yaw_rate_radps
        hold = yaw_now if yaw_hold_rad is None else yaw_hold_rad
        self.last_setpoint = TrajectorySetpoint(
            tuple(sp.pos_ned_m), tuple(v_sp), (a_n, a_e, a_sp[2]),
            yaw_sp if fin(yaw_sp) else hold, yaw_rate_sp,
        )  # fmt: skip
        if not fin(yaw_sp) and fin(yaw_rate_sp):
            self._yaw_cmd = None
            if not all(map(fin, (roll, pitch, thrust, yaw_rate_sp))):
                return IDLE_COMMAND
            return InnerLoopCommand(
                roll_rad=roll, pitch_rad=pitch, yaw_rate_radps=yaw_rate_sp, thrust_norm=thrust,
                yaw_mode=YawMode.RATE, attitude_mode=AttitudeMode.ANGLE,
            )  # fmt: skip
        target = yaw_sp if fin(yaw_sp) else hold
        if not fin(constraints.yaw_rate_radps):
            self._yaw_cmd = target
        else:
            if self._yaw_cmd is None:
                self._yaw_cmd = yaw_now
            step = constraints.yaw_rate_radps * dt
            self._yaw_cmd = _wrap_pi(
                self._yaw_cmd + _clamp(_wrap_pi(target - self._yaw_cmd), -step, step)
            )
        yaw_cmd = self._yaw_cmd
        if not all(map(fin, (roll, pitch, thrust, yaw_cmd))):
            return IDLE_COMMAND
        return InnerLoopCommand(
            roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw_cmd, thrust_norm=thrust,
            yaw_mode=YawMode.ANGLE, attitude_mode=AttitudeMode.ANGLE,
        )  # fmt: skip
