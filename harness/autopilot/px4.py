"""PX4 conventions of the simulated vehicle (the behaviour the vehicle had before the dialect
split, unchanged): PX4 custom_mode encoding (main/sub mode), DO_SET_MODE / SET_MODE as PX4 reads
them; everything else is the :class:`~harness.autopilot.conventions.AutopilotConventions` default.
"""

from __future__ import annotations

import math

from harness.autopilot.conventions import MAV_AUTOPILOT_PX4, AutopilotConventions
from harness.autopilot.modes import FlightMode, custom_mode, from_px4
from link_protocol.modes import split_px4_custom_mode


class Px4Conventions(AutopilotConventions):
    name = "PX4"
    mav_autopilot = MAV_AUTOPILOT_PX4

    def custom_mode(self, mode: FlightMode, number: int | None) -> int:
        return custom_mode(mode)

    def mode_from_do_set_mode(self, p: list[float]) -> tuple[FlightMode | None, int | None, str]:
        main = int(p[1]) if math.isfinite(p[1]) else 0
        sub = int(p[2]) if math.isfinite(p[2]) else 0
        return from_px4(main, sub), None, f"{main}/{sub}"

    def mode_from_set_mode(
        self, base_mode: int, custom: int
    ) -> tuple[FlightMode | None, int | None, str]:
        main, sub = split_px4_custom_mode(custom)
        return from_px4(main, sub), None, f"{main}/{sub}"
