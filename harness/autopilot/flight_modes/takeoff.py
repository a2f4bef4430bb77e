"""TAKEOFF (PX4 AUTO.TAKEOFF; ArduCopter's GUIDED take-off): climb straight up to the take-off
altitude at ``MPC_TKO_SPEED`` and report ``finished`` within 0.1 m of it (the commander then
loiters there, as PX4 does). The altitude: MAV_CMD_NAV_TAKEOFF's param 7 (AMSL) when given, else
``MIS_TAKEOFF_ALT`` above home.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from harness.autopilot.flight_modes.base import (
    LANDED_STATE_TAKEOFF,
    FlightTask,
    line_limits,
    position_of,
)
from harness.autopilot.modes import FlightMode
from harness.autopilot.trajectory import StraightLine, TrajectorySetpoint

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.dynamics.state import VehicleState

#: within this of the take-off altitude the take-off is complete [m]
REACHED_M = 0.1


class Takeoff(FlightTask):
    """Climb to ``target_z_ned_m`` (local NED z) over the current position."""

    mode = FlightMode.TAKEOFF

    def __init__(self, target_z_ned_m: float) -> None:
        super().__init__()
        self.target_z = target_z_ned_m
        self.xy = (0.0, 0.0)
        self.line = StraightLine()
        self.landed_state_hint = LANDED_STATE_TAKEOFF

    def activate(self, c: Commander, now_s: float, state: VehicleState) -> None:
        super().activate(c, now_s, state)
        pos = position_of(state)
        self.xy = (pos[0], pos[1])
        self.line.reset(pos, (0.0, 0.0, 0.0) if c.landed else state.vel_ned_mps.tolist())

    def update(self, c: Commander, now_s: float, state: VehicleState) -> TrajectorySetpoint:
        dt = self._dt(now_s)
        cruise, _up, down, acc_xy, acc_z, jerk = line_limits(c)
        up = min(c.params["MPC_TKO_SPEED"], c.params["MPC_Z_VEL_MAX_UP"])
        target = (self.xy[0], self.xy[1], self.target_z)
        sp = self.line.step(dt, target, cruise, up, down, acc_xy, acc_z, jerk)
        if not c.landed and float(state.pos_ned_m[2]) <= self.target_z + REACHED_M:
            self.finished = True
        return TrajectorySetpoint(
            sp.pos_ned_m, sp.vel_ned_mps, sp.acc_ned_mps2, yaw_rad=self.yaw_hold_rad
        )

    def goal_ned_m(self) -> tuple[float, float, float] | None:
        return (self.xy[0], self.xy[1], self.target_z)
