"""A small multicopter position/altitude controller for the modes the vehicle flies itself.

HOLD, LAND, TAKEOFF (and ALTCTL/POSCTL with sticks) need the simulated autopilot to fly without an
external controller. This is a cascaded P-position / PI-velocity controller in the style of PX4's
``mc_pos_control`` that outputs an :class:`InnerLoopCommand` (roll/pitch angle, yaw angle, raw
collective thrust).

Thrust model: the aircraft has a dead band; below ``MPC_THR_MIN`` the props produce no lift and
``MPC_THR_HOVER`` hovers. Between them we assume lift proportional to ``thrust - thr_min``, so the
collective for a vertical specific force ``f`` (m/s^2, up) is
``thr_min + (hover - thr_min) * f / g``. The vertical velocity integrator corrects a wrong hover
value online; :attr:`PositionController.hover_thrust_estimate` reports the corrected value.
"""

from __future__ import annotations

import math

from harness.autopilot.params import ParameterTable
from harness.dynamics.state import AttitudeMode, InnerLoopCommand, VehicleState, YawMode

G = 9.80665


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class PositionController:
    def __init__(self, params: ParameterTable) -> None:
        self.params = params
        self._i_acc_down = 0.0  # integral of vertical velocity error, as an acceleration [m/s^2]
        self._last_t: float | None = None

    def reset(self) -> None:
        self._last_t = None

    def reset_integrator(self) -> None:
        self._i_acc_down = 0.0

    @property
    def hover_thrust_estimate(self) -> float:
        p = self.params
        thr_min = p["MPC_THR_MIN"]
        hover = p["MPC_THR_HOVER"]
        return thr_min + (hover - thr_min) * (G - self._i_acc_down) / G

    def update(
        self,
        now_s: float,
        state: VehicleState,
        pos_sp_ned_m: tuple[float, float, float],
        yaw_sp_rad: float,
        vel_ff_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0),
        hold_xy: bool = True,
        hold_z: bool = True,
        integrate: bool = True,
    ) -> InnerLoopCommand:
        """One control step. ``hold_xy``/``hold_z`` False: track the velocity feedforward only."""
        p = self.params
        dt = 0.0 if self._last_t is None else _clamp(now_s - self._last_t, 0.0, 0.1)
        self._last_t = now_s
        pos = state.pos_ned_m
        vel = state.vel_ned_mps

        # vertical: position -> velocity -> acceleration
        vz_sp = vel_ff_ned_mps[2]
        if hold_z:
            vz_sp += p["MPC_Z_P"] * (pos_sp_ned_m[2] - float(pos[2]))
        vz_sp = _clamp(vz_sp, -p["MPC_Z_VEL_MAX_UP"], p["MPC_Z_VEL_MAX_DN"])
        ez = vz_sp - float(vel[2])
        if integrate and p["MPC_USE_HTE"] >= 1 and abs(ez) < 1.0:  # conditional anti-windup
            self._i_acc_down = _clamp(self._i_acc_down + p["MPC_Z_VEL_I_ACC"] * ez * dt, -3.0, 3.0)
        a_down = p["MPC_Z_VEL_P_ACC"] * ez + self._i_acc_down

        # horizontal
        vn_sp, ve_sp = vel_ff_ned_mps[0], vel_ff_ned_mps[1]
        if hold_xy:
            vn_sp += p["MPC_XY_P"] * (pos_sp_ned_m[0] - float(pos[0]))
            ve_sp += p["MPC_XY_P"] * (pos_sp_ned_m[1] - float(pos[1]))
        vmax = p["MPC_XY_VEL_MAX"]
        vnorm = math.hypot(vn_sp, ve_sp)
        if vnorm > vmax > 0.0:
            vn_sp *= vmax / vnorm
            ve_sp *= vmax / vnorm
        kv = p["MPC_XY_VEL_P_ACC"]
        a_n = kv * (vn_sp - float(vel[0]))
        a_e = kv * (ve_sp - float(vel[1]))

        # acceleration -> tilt (yaw-rotated) and collective
        yaw = float(state.euler_rad[2])
        cy, sy = math.cos(yaw), math.sin(yaw)
        a_fwd = cy * a_n + sy * a_e
        a_right = -sy * a_n + cy * a_e
        f_up = max(G - a_down, 0.1 * G)
        tilt_max = math.radians(min(p["MPC_TILTMAX_AIR"], 45.0))
        pitch = _clamp(-math.atan2(a_fwd, f_up), -tilt_max, tilt_max)
        roll = _clamp(math.atan2(a_right, f_up), -tilt_max, tilt_max)
        cos_tilt = max(math.cos(roll) * math.cos(pitch), 0.5)

        thr_min = p["MPC_THR_MIN"]
        hover = p["MPC_THR_HOVER"]
        thrust = thr_min + (hover - thr_min) * (G - a_down) / G / cos_tilt
        thrust = _clamp(thrust, 0.0, p["MPC_THR_MAX"])
        if not all(math.isfinite(v) for v in (roll, pitch, yaw_sp_rad, thrust)):
            return InnerLoopCommand()
        return InnerLoopCommand(
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=yaw_sp_rad,
            thrust_norm=thrust,
            yaw_mode=YawMode.ANGLE,
            attitude_mode=AttitudeMode.ANGLE,
        )
