"""Descend: PX4's landing without a horizontal position (``NAVIGATION_STATE_DESCEND``,
reported as AUTO.LAND) and ArduCopter's LAND after an EKF failsafe: level attitude, no
horizontal control at all, down at the landing speed on the height estimate.

What the position-loss failsafe (:mod:`harness.autopilot.failsafes`) flies when the estimate
has no valid horizontal position: a :class:`~.land.Land` would hold a drifting position.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from harness.autopilot.flight_modes.base import LANDED_STATE_LANDING, FlightTask
from harness.autopilot.flight_modes.land import descent_speed_mps
from harness.autopilot.modes import FlightMode
from harness.autopilot.trajectory import TrajectorySetpoint

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.dynamics.state import VehicleState

_NAN = math.nan


class Descend(FlightTask):
    """Level, no horizontal demand, descend at the landing speed profile."""

    mode = FlightMode.LAND

    def __init__(self) -> None:
        super().__init__()
        self.landed_state_hint = LANDED_STATE_LANDING

    def update(self, c: Commander, now_s: float, state: VehicleState) -> TrajectorySetpoint:
        self._dt(now_s)
        vz = descent_speed_mps(c.params, float(state.agl_m))
        return TrajectorySetpoint(
            (_NAN, _NAN, _NAN), (_NAN, _NAN, vz), (0.0, 0.0, _NAN), yaw_rad=self.yaw_hold_rad
        )
