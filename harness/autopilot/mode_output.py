"""What each flight mode flies: the commander's inner-loop command per tick (offboard via the
dialect's conventions, the manual attitude modes, and the position-controlled auto modes
HOLD/LAND/TAKEOFF/ALTCTL/POSCTL).

A mixin of :class:`~harness.autopilot.commander.Commander`; split off from the mode *switching*
rules (:mod:`.mode_switching`) as PX4 and ArduPilot keep their modes' flying code apart.
"""

from __future__ import annotations

import math

from harness.autopilot.mav_constants import MAX_ROLLPITCH_RATE_RADPS, MAX_YAW_RATE_RADPS
from harness.autopilot.modes import FlightMode
from harness.autopilot.setpoint_input import _finite
from harness.dynamics.state import (
    IDLE_COMMAND,
    AttitudeMode,
    InnerLoopCommand,
    VehicleState,
    YawMode,
)


class ModeOutput:
    """``inner_loop_command`` (mixin of :class:`~harness.autopilot.commander.Commander`)."""

    def inner_loop_command(self, now_s: float, state: VehicleState) -> InnerLoopCommand:
        """The command for the FDM this tick (always finite)."""
        if not self.armed:
            self.controller.reset()
            return IDLE_COMMAND
        mode = self.mode
        if mode == FlightMode.OFFBOARD:
            cmd = self.conventions.attitude_command(self, now_s, state)
        elif mode in (FlightMode.MANUAL, FlightMode.STABILIZED, FlightMode.ACRO):
            cmd = self._manual_command()
        else:
            cmd = self._auto_command(now_s, state)
        if not _finite(
            cmd.roll_rad,
            cmd.pitch_rad,
            cmd.yaw_rad,
            cmd.yaw_rate_radps,
            cmd.thrust_norm,
            cmd.roll_rate_radps,
            cmd.pitch_rate_radps,
        ):
            self.stats.nonfinite_output += 1
            return IDLE_COMMAND
        return cmd

    def _manual_thrust(self, z: float) -> float:
        p = self.params
        if z <= 0.02:
            return 0.0
        lo, hover, hi = p["MPC_THR_MIN"], self.hover_thrust_estimate, p["MPC_THR_MAX"]
        if z <= 0.5:
            return lo + (hover - lo) * z / 0.5
        return hover + (hi - hover) * (z - 0.5) / 0.5

    def _manual_command(self) -> InnerLoopCommand:
        m = self._manual
        if m is None:
            return IDLE_COMMAND
        p = self.params
        if self.mode == FlightMode.ACRO:
            return InnerLoopCommand(
                roll_rate_radps=m.y * MAX_ROLLPITCH_RATE_RADPS,
                pitch_rate_radps=m.x * MAX_ROLLPITCH_RATE_RADPS,
                yaw_rate_radps=m.r * MAX_YAW_RATE_RADPS,
                thrust_norm=self._manual_thrust(m.z),
                yaw_mode=YawMode.RATE,
                attitude_mode=AttitudeMode.BODY_RATE,
            )
        tilt = math.radians(p["MPC_MAN_TILT_MAX"])
        return InnerLoopCommand(
            roll_rad=m.y * tilt,
            pitch_rad=-m.x * tilt,
            yaw_rate_radps=m.r * math.radians(p["MPC_MAN_Y_MAX"]),
            thrust_norm=self._manual_thrust(m.z),
            yaw_mode=YawMode.RATE,
            attitude_mode=AttitudeMode.ANGLE,
        )

    def _auto_command(self, now_s: float, state: VehicleState) -> InnerLoopCommand:
        p = self.params
        mode = self.mode
        pos = state.pos_ned_m
        if self._need_target:
            self._target_ned_m = (float(pos[0]), float(pos[1]), float(pos[2]))
            self._target_yaw_rad = float(state.euler_rad[2])
            self._need_target = False
            self.controller.reset()
        tn, te, tz = self._target_ned_m
        if self.landed and mode in (FlightMode.HOLD, FlightMode.LAND):
            # on the ground: idle props (below the dead band), wait for auto-disarm
            self.controller.reset()
            return IDLE_COMMAND
        if mode == FlightMode.LAND:
            return self.controller.update(
                now_s,
                state,
                (tn, te, tz),
                self._target_yaw_rad,
                vel_ff_ned_mps=(0.0, 0.0, p["MPC_LAND_SPEED"]),
                hold_z=False,
            )
        if mode == FlightMode.TAKEOFF:
            return self.controller.update(
                now_s, state, (tn, te, self._takeoff_z), self._target_yaw_rad
            )
        if mode in (FlightMode.ALTCTL, FlightMode.POSCTL) and self._manual is not None:
            m = self._manual
            dz = m.z - 0.5
            dz = 0.0 if abs(dz) < 0.05 else dz
            vz = -dz * 2.0 * (p["MPC_Z_VEL_MAX_UP"] if dz > 0 else p["MPC_Z_VEL_MAX_DN"])
            yaw = float(state.euler_rad[2])
            vf, vr = m.x * p["MPC_XY_VEL_MAX"], m.y * p["MPC_XY_VEL_MAX"]
            vn = math.cos(yaw) * vf - math.sin(yaw) * vr
            ve = math.sin(yaw) * vf + math.cos(yaw) * vr
            dt_ahead = 0.0 if self.controller._last_t is None else now_s - self.controller._last_t
            if vz != 0.0:
                tz = float(pos[2])
            if vn != 0.0 or ve != 0.0:
                tn, te = float(pos[0]), float(pos[1])
            self._target_yaw_rad += m.r * math.radians(p["MPC_MAN_Y_MAX"]) * max(dt_ahead, 0.0)
            self._target_ned_m = (tn, te, tz)
            return self.controller.update(
                now_s,
                state,
                (tn, te, tz),
                self._target_yaw_rad,
                vel_ff_ned_mps=(vn, ve, vz),
                hold_xy=(vn == 0.0 and ve == 0.0),
                hold_z=(vz == 0.0),
            )
        # HOLD (and ALTCTL/POSCTL without sticks)
        return self.controller.update(now_s, state, (tn, te, tz), self._target_yaw_rad)
