"""RETURN (PX4 AUTO.RTL, ArduCopter RTL): climb, fly home, descend, land, disarm.

PX4's sequence (``RTL_TYPE`` 0, home as the destination):

1. climb to the return height above home: ``RTL_RETURN_ALT``, shrunk inside the cone of
   half-angle ``RTL_CONE_ANG`` above home (at a horizontal distance ``d`` the cone's height is
   ``d / tan(RTL_CONE_ANG)``), never below ``RTL_DESCEND_ALT`` and never below the height the
   vehicle already has (it does not descend first);
2. fly home at that height at the auto cruise speed;
3. descend over home to ``RTL_DESCEND_ALT`` (when higher), wait ``RTL_LAND_DELAY`` (-1: stay);
4. land (the LAND speed profile); the commander disarms on touchdown.

ArduCopter's RTL is the same shape with its own parameters (``RTL_ALT`` in cm, ``RTL_LOIT_TIME``
in ms, no cone), given to :class:`ReturnToLaunch` by its dialect. Entered on the ground the vehicle
stays there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from harness.autopilot.flight_modes.base import (
    LANDED_STATE_LANDING,
    FlightTask,
    line_limits,
    position_of,
)
from harness.autopilot.flight_modes.land import descent_speed_mps
from harness.autopilot.modes import FlightMode
from harness.autopilot.trajectory import StraightLine, TrajectorySetpoint

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.dynamics.state import VehicleState

CLIMB, RETURN, DESCEND, LOITER, LAND = "climb", "return", "descend", "loiter", "land"
LANDED = "on ground"


@dataclass(frozen=True, slots=True)
class ReturnSettings:
    """The return's heights above home [m], the delay before landing [s] (< 0: forever) and
    the cone half-angle [deg] (0: none)."""

    return_alt_m: float
    descend_alt_m: float
    land_delay_s: float
    cone_deg: float = 0.0


def px4_return_settings(c: Commander) -> ReturnSettings:
    p = c.params
    return ReturnSettings(
        p["RTL_RETURN_ALT"], p["RTL_DESCEND_ALT"], p["RTL_LAND_DELAY"], p["RTL_CONE_ANG"]
    )


def return_height_m(s: ReturnSettings, distance_m: float, height_now_m: float) -> float:
    """The height above home the return flies at (step 1 of the module docstring)."""
    h = s.return_alt_m
    if 0.0 < s.cone_deg < 90.0:
        h = min(h, max(s.descend_alt_m, distance_m / math.tan(math.radians(s.cone_deg))))
    return max(h, height_now_m)


class ReturnToLaunch(FlightTask):
    """The return (see the module docstring); ``settings`` None: PX4's RTL_* parameters."""

    mode = FlightMode.RTL

    def __init__(self, settings: ReturnSettings | None = None) -> None:
        super().__init__()
        self.settings_request = settings
        self.settings: ReturnSettings | None = None
        self.phase = CLIMB
        self.line = StraightLine()
        self.home = (0.0, 0.0, 0.0)
        self.cruise_z = 0.0
        self._loiter_until: float | None = None
        self._climb_target = (0.0, 0.0, 0.0)

    def activate(self, c: Commander, now_s: float, state: VehicleState) -> None:
        super().activate(c, now_s, state)
        s = self.settings_request or px4_return_settings(c)
        self.settings = s
        pos = position_of(state)
        self.home = c.home_ned_m if c.home_ned_m is not None else pos
        self.line.reset(pos, (0.0, 0.0, 0.0) if c.landed else state.vel_ned_mps.tolist())
        if c.landed:
            self.phase = LANDED
            return
        distance = math.hypot(pos[0] - self.home[0], pos[1] - self.home[1])
        height = self.home[2] - pos[2]
        self.cruise_z = self.home[2] - return_height_m(s, distance, height)
        self._climb_target = (pos[0], pos[1], self.cruise_z)
        self.phase = CLIMB
        self.landed_state_hint = None
        self._loiter_until = None

    def _next(self, now_s: float) -> None:
        s = self.settings
        assert s is not None
        if self.phase == CLIMB:
            self.phase = RETURN
        elif self.phase == RETURN:
            self.phase = DESCEND
        elif self.phase == DESCEND:
            self.phase = LOITER
            self._loiter_until = math.inf if s.land_delay_s < 0 else now_s + s.land_delay_s
        elif self.phase == LOITER:
            self.phase = LAND
            self.landed_state_hint = LANDED_STATE_LANDING

    def update(self, c: Commander, now_s: float, state: VehicleState) -> TrajectorySetpoint:
        dt = self._dt(now_s)
        s = self.settings
        assert s is not None
        hx, hy, hz = self.home
        yaw = self.yaw_hold_rad
        if self.phase == LANDED:
            return TrajectorySetpoint(position_of(state), (0.0, 0.0, 0.0), yaw_rad=yaw)
        if self.phase == LAND:
            vz = descent_speed_mps(c.params, float(state.agl_m))
            return TrajectorySetpoint((hx, hy, math.nan), (0.0, 0.0, vz), yaw_rad=yaw)
        if self.phase == LOITER and self._loiter_until is not None and now_s >= self._loiter_until:
            self._next(now_s)
            return self.update(c, now_s, state)
        if self.phase == CLIMB:
            target = self._climb_target
        elif self.phase == RETURN:
            target = (hx, hy, self.cruise_z)
        else:  # DESCEND, LOITER
            target = (hx, hy, min(max(self.cruise_z, hz - s.descend_alt_m), hz))
        cruise, up, down, acc_xy, acc_z, jerk = line_limits(c)
        sp = self.line.step(dt, target, cruise, up, down, acc_xy, acc_z, jerk)
        if self.line.arrived and self.phase in (CLIMB, RETURN, DESCEND):
            self._next(now_s)
        return TrajectorySetpoint(sp.pos_ned_m, sp.vel_ned_mps, sp.acc_ned_mps2, yaw_rad=yaw)

    def status(self) -> dict:
        return {"phase": self.phase}

    def goal_ned_m(self) -> tuple[float, float, float] | None:
        return self.home
