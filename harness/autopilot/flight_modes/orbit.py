"""ORBIT (MAV_CMD_DO_ORBIT; PX4 reports it as POSCTL sub mode ORBIT): circle a centre at a radius
and tangential speed, yawing as asked.

DO_ORBIT's parameters, as PX4 reads them: radius (positive clockwise seen from above, negative
counter-clockwise; NaN: keep, 1 m at first), tangential velocity (NaN: keep, 1 m/s at first),
yaw behaviour (ORBIT_YAW_BEHAVIOUR: 0 front to the centre, 1 hold the initial heading, 2
uncontrolled, 3 along the tangent, 4 RC-controlled: held here), centre latitude/longitude (NaN:
the current position), altitude AMSL (NaN: the current one). The speed is limited so that the
centripetal acceleration stays within ``MPC_ACC_HOR`` and the radius to ``MC_ORBIT_RAD_MAX``.

The vehicle first flies a straight line to the nearest point of the circle, then follows a
reference point that moves along the circle at the orbit's angular rate (position, tangential
velocity and centripetal acceleration as feed-forward).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from harness.autopilot.flight_modes.base import FlightTask, line_limits, position_of
from harness.autopilot.modes import FlightMode
from harness.autopilot.trajectory import StraightLine, TrajectorySetpoint

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.dynamics.state import VehicleState

YAW_FRONT_TO_CENTER = 0
YAW_HOLD_INITIAL = 1
YAW_UNCONTROLLED = 2
YAW_FRONT_TANGENT = 3
YAW_RC_CONTROLLED = 4
DEFAULT_RADIUS_M = 1.0
DEFAULT_SPEED_MPS = 1.0


class Orbit(FlightTask):
    """Orbit ``center_ne`` (None: the current position) at NED height ``z`` (NaN: current)."""

    mode = FlightMode.ORBIT

    def __init__(
        self,
        center_ne: tuple[float, float] | None,
        z: float,
        radius_m: float,
        speed_mps: float,
        yaw_behaviour: int,
    ) -> None:
        super().__init__()
        self.center_request = center_ne
        self.z_request = z
        self.radius_m = radius_m if math.isfinite(radius_m) and radius_m != 0 else DEFAULT_RADIUS_M
        self.speed_mps = abs(speed_mps) if math.isfinite(speed_mps) else DEFAULT_SPEED_MPS
        self.yaw_behaviour = yaw_behaviour
        self.center = (0.0, 0.0)
        self.z = 0.0
        self.line = StraightLine()
        self.approaching = True
        self.theta = 0.0

    def activate(self, c: Commander, now_s: float, state: VehicleState) -> None:
        super().activate(c, now_s, state)
        p = c.params
        pos = position_of(state)
        self.center = self.center_request if self.center_request is not None else pos[:2]
        self.z = self.z_request if math.isfinite(self.z_request) else pos[2]
        r_max = p["MC_ORBIT_RAD_MAX"]
        self.radius_m = math.copysign(min(max(abs(self.radius_m), 1.0), r_max), self.radius_m)
        v_max = min(math.sqrt(p["MPC_ACC_HOR"] * abs(self.radius_m)), p["MPC_XY_VEL_MAX"])
        self.speed_mps = min(self.speed_mps, v_max)
        self.line.reset(pos, (0.0, 0.0, 0.0) if c.landed else state.vel_ned_mps.tolist())
        self.approaching = True

    def _circle_point(self, theta: float) -> tuple[float, float]:
        r = abs(self.radius_m)
        return self.center[0] + r * math.cos(theta), self.center[1] + r * math.sin(theta)

    def update(self, c: Commander, now_s: float, state: VehicleState) -> TrajectorySetpoint:
        dt = self._dt(now_s)
        pos = position_of(state)
        cn, ce = self.center
        r = abs(self.radius_m)
        direction = 1.0 if self.radius_m > 0 else -1.0  # +1 clockwise (north -> east)
        if self.approaching:
            ref = self.line.pos if self.line.pos is not None else pos
            theta = (
                math.atan2(ref[1] - ce, ref[0] - cn)
                if math.hypot(ref[0] - cn, ref[1] - ce) > 1e-6
                else 0.0
            )
            tn, te = self._circle_point(theta)
            cruise, up, down, acc_xy, acc_z, jerk = line_limits(c)
            sp = self.line.step(dt, (tn, te, self.z), cruise, up, down, acc_xy, acc_z, jerk)
            if self.line.arrived:
                self.approaching = False
                self.theta = theta
            return TrajectorySetpoint(
                sp.pos_ned_m, sp.vel_ned_mps, sp.acc_ned_mps2, yaw_rad=self._yaw(pos, theta)
            )
        self.theta += direction * self.speed_mps / r * dt
        n, e = self._circle_point(self.theta)
        ur = (math.cos(self.theta), math.sin(self.theta))
        ut = (-direction * ur[1], direction * ur[0])
        v = self.speed_mps
        a_c = v * v / r
        return TrajectorySetpoint(
            (n, e, self.z),
            (v * ut[0], v * ut[1], 0.0),
            (-a_c * ur[0], -a_c * ur[1], math.nan),
            yaw_rad=self._yaw(pos, self.theta),
        )

    def _yaw(self, pos: tuple[float, float, float], theta: float) -> float:
        b = self.yaw_behaviour
        if b == YAW_FRONT_TO_CENTER:
            dn, de = self.center[0] - pos[0], self.center[1] - pos[1]
            if math.hypot(dn, de) < 0.5:
                return math.nan if self.yaw_hold_rad is None else self.yaw_hold_rad
            return math.atan2(de, dn)
        if b == YAW_FRONT_TANGENT:
            direction = 1.0 if self.radius_m > 0 else -1.0
            return math.atan2(direction * math.cos(theta), -direction * math.sin(theta))
        return math.nan if self.yaw_hold_rad is None else self.yaw_hold_rad

    def goal_ned_m(self) -> tuple[float, float, float] | None:
        return (self.center[0], self.center[1], self.z)

    def status(self) -> dict:
        return {"radius_m": self.radius_m, "center_ne_m": self.center, "z_ned_m": self.z}
