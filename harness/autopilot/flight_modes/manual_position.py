"""ALTCTL and POSCTL with MANUAL_CONTROL sticks: the throttle stick commands a climb rate
(centre +-5 % holds the altitude, full deflection ``MPC_Z_VEL_MAX_UP/DN``), pitch/roll sticks a
horizontal velocity in the heading frame (full deflection ``MPC_VEL_MANUAL``), the yaw stick a
yaw rate (``MPC_MAN_Y_MAX``); a centred axis holds its position. Without stick input the vehicle
holds where it is.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from harness.autopilot.flight_modes.base import FlightTask, position_of
from harness.autopilot.modes import FlightMode
from harness.autopilot.trajectory import TrajectorySetpoint

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.dynamics.state import VehicleState

_NAN = math.nan


class ManualPosition(FlightTask):
    """Stick-driven velocity with position hold on centred axes (ALTCTL and POSCTL)."""

    mode = FlightMode.POSCTL
    auto = False

    def __init__(self) -> None:
        super().__init__()
        self.target = (0.0, 0.0, 0.0)

    def activate(self, c: Commander, now_s: float, state: VehicleState) -> None:
        super().activate(c, now_s, state)
        self.target = position_of(state)

    def update(self, c: Commander, now_s: float, state: VehicleState) -> TrajectorySetpoint:
        dt = self._dt(now_s)
        m = c.manual_input
        tn, te, tz = self.target
        if m is None:
            return TrajectorySetpoint((tn, te, tz), (0.0, 0.0, 0.0), yaw_rad=self.yaw_hold_rad)
        p = c.params
        pos = position_of(state)
        dz = m.z - 0.5
        dz = 0.0 if abs(dz) < 0.05 else dz
        vz = -dz * 2.0 * (p["MPC_Z_VEL_MAX_UP"] if dz > 0 else p["MPC_Z_VEL_MAX_DN"])
        yaw = float(state.euler_rad[2])
        vf, vr = m.x * p["MPC_VEL_MANUAL"], m.y * p["MPC_VEL_MANUAL"]
        vn = math.cos(yaw) * vf - math.sin(yaw) * vr
        ve = math.sin(yaw) * vf + math.cos(yaw) * vr
        if vz != 0.0:
            tz = pos[2]
        if vn != 0.0 or ve != 0.0:
            tn, te = pos[0], pos[1]
        assert self.yaw_hold_rad is not None
        self.yaw_hold_rad += m.r * math.radians(p["MPC_MAN_Y_MAX"]) * dt
        self.target = (tn, te, tz)
        hold_xy, hold_z = vn == 0.0 and ve == 0.0, vz == 0.0
        return TrajectorySetpoint(
            (tn if hold_xy else _NAN, te if hold_xy else _NAN, tz if hold_z else _NAN),
            (vn, ve, vz),
            yaw_rad=self.yaw_hold_rad,
        )
