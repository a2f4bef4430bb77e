"""HOLD (PX4 AUTO.LOITER; ArduCopter LOITER, POSHOLD, BRAKE and GUIDED without a target) and
goto (MAV_CMD_DO_REPOSITION, what MAVSDK's ``goto_location`` sends): hold a point, or fly a
straight line to a new one at the auto speeds and hold it there.

Entered in the air without a target, the vehicle brakes to its stopping point (current position
plus ``v |v| / (2 a)``, ``a`` the auto modes' acceleration limits) instead of snapping back to
where the mode was engaged, as PX4's loiter does. Entered on the ground it holds the ground (the
take-off gate keeps the props idle) until a reposition target above asks it to climb.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from harness.autopilot.flight_modes.base import (
    FlightTask,
    line_limits,
    position_of,
    stopping_point,
)
from harness.autopilot.modes import FlightMode
from harness.autopilot.trajectory import StraightLine, TrajectorySetpoint

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.dynamics.state import VehicleState


class Hold(FlightTask):
    """Hold position, or go to ``target_ned_m`` (NaN components: keep the current one) with an
    optional ``yaw_rad`` there (NaN: keep the heading)."""

    mode = FlightMode.HOLD

    def __init__(
        self,
        target_ned_m: tuple[float, float, float] | None = None,
        yaw_rad: float = math.nan,
    ) -> None:
        super().__init__()
        self.target_request = target_ned_m
        self.yaw_request = yaw_rad
        self.target: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.line = StraightLine()

    def activate(self, c: Commander, now_s: float, state: VehicleState) -> None:
        super().activate(c, now_s, state)
        pos = position_of(state)
        vel = [0.0, 0.0, 0.0] if c.landed else state.vel_ned_mps.tolist()
        stop = stopping_point(c, state)
        req = self.target_request
        if req is None:
            self.target = stop
        else:
            self.target = tuple(
                r if math.isfinite(r) else s for r, s in zip(req, stop, strict=True)
            )
        if math.isfinite(self.yaw_request):
            self.yaw_hold_rad = self.yaw_request
        self.line.reset(pos, vel)

    def update(self, c: Commander, now_s: float, state: VehicleState) -> TrajectorySetpoint:
        dt = self._dt(now_s)
        cruise, up, down, acc_xy, acc_z, jerk = line_limits(c)
        sp = self.line.step(dt, self.target, cruise, up, down, acc_xy, acc_z, jerk)
        return TrajectorySetpoint(
            sp.pos_ned_m, sp.vel_ned_mps, sp.acc_ned_mps2, yaw_rad=self.yaw_hold_rad
        )

    def status(self) -> dict:
        return {"target_ned_m": self.target}

    def goal_ned_m(self) -> tuple[float, float, float] | None:
        return self.target
