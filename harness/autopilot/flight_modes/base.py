"""The interface every position-controlled mode implements (PX4 calls them flight tasks and
navigator modes, ArduCopter ``Mode`` classes): activated on entry with the estimate of that tick,
then asked once per tick for a :class:`~harness.autopilot.trajectory.TrajectorySetpoint` that the
commander's :class:`~harness.autopilot.position_control.PositionControl` flies.

A task reads the commander (parameters, home, landed state, the last offboard target) and never
changes it; it reports ``finished`` (take-off done, ...) and the commander decides what follows.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

from harness.autopilot.modes import FlightMode
from harness.autopilot.trajectory import Constraints, TrajectorySetpoint

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.dynamics.state import VehicleState

#: MAV_LANDED_STATE a task may report while airborne (EXTENDED_SYS_STATE)
LANDED_STATE_TAKEOFF = 3
LANDED_STATE_LANDING = 4


def position_of(state: VehicleState) -> tuple[float, float, float]:
    p = state.pos_ned_m
    return float(p[0]), float(p[1]), float(p[2])


def stopping_point(c: Commander, state: VehicleState) -> tuple[float, float, float]:
    """Where braking at the auto modes' acceleration limits stops the vehicle: its position plus
    ``v |v| / (2 a)`` (PX4's loiter and ArduCopter's brake aim there, not at where they were
    engaged)."""
    pos = position_of(state)
    if c.landed:
        return pos
    vel = state.vel_ned_mps.tolist()
    a = max(c.params["MPC_ACC_HOR"], 0.1)
    az = max(min(c.params["MPC_ACC_UP_MAX"], c.params["MPC_ACC_DOWN_MAX"]), 0.1)
    speed = math.hypot(vel[0], vel[1])
    return (
        pos[0] + vel[0] * speed / (2 * a),
        pos[1] + vel[1] * speed / (2 * a),
        pos[2] + vel[2] * abs(vel[2]) / (2 * az),
    )


class FlightTask:
    """One mode's setpoint generator (see the module docstring)."""

    #: the commander mode this task flies
    mode: ClassVar[FlightMode]
    #: the auto modes' limits (MPC_XY_CRUISE, MPC_Z_V_AUTO_*), else the offboard ones
    auto: ClassVar[bool] = True

    def __init__(self) -> None:
        self.finished = False
        #: the yaw held when a setpoint leaves yaw free [rad]
        self.yaw_hold_rad: float | None = None
        #: LANDED_STATE_TAKEOFF / _LANDING while in that phase, else None (plain IN_AIR)
        self.landed_state_hint: int | None = None
        self._last_t: float | None = None

    def activate(self, c: Commander, now_s: float, state: VehicleState) -> None:
        """Entry (and re-entry after arming or touchdown): capture what the mode starts from."""
        self.finished = False
        self._last_t = now_s
        self.yaw_hold_rad = float(state.euler_rad[2])

    def _dt(self, now_s: float) -> float:
        dt = 0.0 if self._last_t is None else min(max(now_s - self._last_t, 0.0), 0.1)
        self._last_t = now_s
        return dt

    def update(self, c: Commander, now_s: float, state: VehicleState) -> TrajectorySetpoint:
        raise NotImplementedError

    def constraints(self, c: Commander) -> Constraints:
        return c.position_control.default_constraints(auto=self.auto)

    # -- what the telemetry reports about the task (ORBIT_EXECUTION_STATUS, ...) ---------------
    def status(self) -> dict:
        return {}

    def goal_ned_m(self) -> tuple[float, float, float] | None:
        """Where the task is going (PX4's position_setpoint_triplet.current, which
        POSITION_TARGET_GLOBAL_INT reports), None when it has no fixed goal."""
        return None


def line_limits(c: Commander) -> tuple[float, float, float, float, float, float]:
    """(cruise speed, climb rate, descent rate, horizontal and vertical acceleration, jerk) of
    the auto modes, with a DO_CHANGE_SPEED / DO_REPOSITION ground speed in force."""
    p = c.params
    cruise = min(p["MPC_XY_CRUISE"], p["MPC_XY_VEL_MAX"])
    if c.cruise_speed_mps is not None and math.isfinite(c.cruise_speed_mps):
        cruise = min(max(c.cruise_speed_mps, 0.1), p["MPC_XY_VEL_MAX"])
    up = min(p["MPC_Z_V_AUTO_UP"], p["MPC_Z_VEL_MAX_UP"])
    down = min(p["MPC_Z_V_AUTO_DN"], p["MPC_Z_VEL_MAX_DN"])
    acc_z = min(p["MPC_ACC_UP_MAX"], p["MPC_ACC_DOWN_MAX"])
    return cruise, up, down, p["MPC_ACC_HOR"], acc_z, p["MPC_JERK_AUTO"]
