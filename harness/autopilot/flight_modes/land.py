"""LAND (PX4 AUTO.LAND, ArduCopter LAND) and the landing phase of the return: hold the
horizontal position and descend at the height-dependent speed PX4 uses: ``MPC_Z_V_AUTO_DN``
above ``MPC_LAND_ALT1``, ``MPC_LAND_SPEED`` below ``MPC_LAND_ALT2``, linear in between. The
height is the one above the ground under the vehicle (the rangefinder's, ``agl_m``). On touchdown
the take-off gate idles the props and the commander disarms.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from harness.autopilot.flight_modes.base import LANDED_STATE_LANDING, FlightTask, position_of
from harness.autopilot.modes import FlightMode
from harness.autopilot.trajectory import TrajectorySetpoint

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.autopilot.params import ParameterTable
    from harness.dynamics.state import VehicleState


def descent_speed_mps(params: ParameterTable, height_m: float) -> float:
    """PX4's landing speed profile at ``height_m`` above ground."""
    fast = min(params["MPC_Z_V_AUTO_DN"], params["MPC_Z_VEL_MAX_DN"])
    slow = min(params["MPC_LAND_SPEED"], fast)
    alt1, alt2 = params["MPC_LAND_ALT1"], params["MPC_LAND_ALT2"]
    if not math.isfinite(height_m) or height_m <= alt2:
        return slow
    if height_m >= alt1 or alt1 <= alt2:
        return fast
    return slow + (fast - slow) * (height_m - alt2) / (alt1 - alt2)


class Land(FlightTask):
    """Descend over ``xy_ned_m`` (None: where the mode was engaged)."""

    mode = FlightMode.LAND

    def __init__(self, xy_ned_m: tuple[float, float] | None = None) -> None:
        super().__init__()
        self.xy_request = xy_ned_m
        self.xy = (0.0, 0.0)
        self.landed_state_hint = LANDED_STATE_LANDING

    def activate(self, c: Commander, now_s: float, state: VehicleState) -> None:
        super().activate(c, now_s, state)
        pos = position_of(state)
        self.xy = self.xy_request if self.xy_request is not None else (pos[0], pos[1])

    def update(self, c: Commander, now_s: float, state: VehicleState) -> TrajectorySetpoint:
        self._dt(now_s)
        vz = descent_speed_mps(c.params, float(state.agl_m))
        return TrajectorySetpoint(
            (self.xy[0], self.xy[1], math.nan), (0.0, 0.0, vz), yaw_rad=self.yaw_hold_rad
        )
