"""OFFBOARD (PX4) and GUIDED (ArduCopter) with position / velocity / acceleration targets: fly
the last target that SET_POSITION_TARGET_LOCAL_NED or _GLOBAL_INT delivered, already converted
to local NED by :mod:`harness.autopilot.position_targets`, with the offboard limits
(``MPC_XY_VEL_MAX``, ``MPC_Z_VEL_MAX_UP/DN``, no auto yaw-rate limit), as PX4 passes an offboard
trajectory setpoint straight to its position controller.

ArduCopter's GUIDED stops (holds the point it brakes to) when a velocity or acceleration target
is older than ``GUID_TIMEOUT``; position targets are held for ever. Without any target yet the
vehicle holds where the mode was engaged.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from harness.autopilot.flight_modes.base import FlightTask, stopping_point
from harness.autopilot.modes import FlightMode
from harness.autopilot.trajectory import TrajectorySetpoint, finite3, hold_at

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.dynamics.state import VehicleState


class OffboardTrajectory(FlightTask):
    """The last position-type target; ``timeout_s`` (ArduCopter GUID_TIMEOUT) stops a stale
    velocity/acceleration target, None never does (PX4's offboard-loss failsafe acts instead)."""

    mode = FlightMode.OFFBOARD
    auto = False

    def __init__(self, timeout_s: float | None = None) -> None:
        super().__init__()
        self.timeout_s = timeout_s
        #: where to hold without a target (NaN components: where the vehicle is then)
        self.hold_request: tuple[float, float, float] = (math.nan, math.nan, math.nan)
        self._hold: TrajectorySetpoint | None = None

    def activate(self, c: Commander, now_s: float, state: VehicleState) -> None:
        super().activate(c, now_s, state)
        self._hold = None

    def update(self, c: Commander, now_s: float, state: VehicleState) -> TrajectorySetpoint:
        self._dt(now_s)
        sp, t = c.trajectory_target, c.trajectory_target_s
        fresh = (
            sp is not None
            and t is not None
            and (self.timeout_s is None or finite3(sp.pos_ned_m) or now_s - t <= self.timeout_s)
        )
        if fresh:
            assert sp is not None
            self._hold = None
            if math.isfinite(sp.yaw_rad):
                self.yaw_hold_rad = sp.yaw_rad
            elif math.isfinite(sp.yaw_rate_radps):
                self.yaw_hold_rad = float(state.euler_rad[2])  # a later hold keeps this heading
            return sp
        if self._hold is None:  # no target yet, or a stale velocity one: brake and hold
            here = stopping_point(c, state)
            at = tuple(
                r if math.isfinite(r) else h for r, h in zip(self.hold_request, here, strict=True)
            )
            self._hold = hold_at(at, self.yaw_hold_rad)
        return self._hold
