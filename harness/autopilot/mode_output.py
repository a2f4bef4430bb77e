"""What each flight mode flies: the commander's inner-loop command per tick (offboard attitude
setpoints via the dialect's conventions, the manual attitude modes, and every position-controlled
mode: its task from :mod:`harness.autopilot.flight_modes` through the position controller).

A mixin of :class:`~harness.autopilot.commander.Commander`; split off from the mode *switching*
rules (:mod:`.mode_switching`) as PX4 and ArduPilot keep their modes' flying code apart.
"""

from __future__ import annotations

import math

from harness.autopilot.flight_modes import default_task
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
            self.position_control.reset()
            return IDLE_COMMAND
        mode = self.mode
        if mode == FlightMode.OFFBOARD and not self._offboard_trajectory:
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
        """The position-controlled modes: the mode's task (made and activated on the first
        tick after a mode change, arming or touchdown) gives the setpoint, the position
        controller flies it."""
        if self.task is None:
            self.task = default_task(self)
            self._need_target = True
        task = self.task
        if self._need_target:
            task.activate(self, now_s, state)
            self._need_target = False
            self.position_control.reset()
        sp = task.update(self, now_s, state)
        return self.position_control.update(
            now_s,
            state,
            sp,
            task.constraints(self),
            landed=self.landed,
            yaw_hold_rad=task.yaw_hold_rad,
        )
