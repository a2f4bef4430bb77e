"""Mode changes of the commander: DO_SET_MODE, the SET_MODE message, and the rules for when a
switch is refused (offboard signal, manual input, crash); the navigation commands that change
modes (take-off, land, return, goto, orbit) are in :mod:`.nav_commands`.

A mixin of :class:`~harness.autopilot.commander.Commander`; the dialect's mode numbers come
from its conventions (PX4 / ArduPilot).
"""

from __future__ import annotations

import math

from harness.autopilot.mav_constants import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    SEV_CRITICAL,
)
from harness.autopilot.modes import MANUAL_MODES, MODE_NAMES, FlightMode


class ModeSwitching:
    """Mode transitions (mixin of :class:`~harness.autopilot.commander.Commander`)."""

    def _set_mode(
        self, mode: FlightMode, failsafe: bool = False, number: int | None = None
    ) -> None:
        if mode != self.mode or number != self.mode_number:
            self.mode = mode
            self.mode_number = number
            self.change_seq += 1
        self.failsafe = failsafe
        self._need_target = True
        self.task = None  # the mode's default task, unless the command sets its own

    def _cmd_set_mode(self, now_s: float, p: list[float]) -> int:
        if not math.isfinite(p[0]) or not (int(p[0]) & 1):  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            return MAV_RESULT_DENIED
        return self._change_mode(now_s, *self.conventions.mode_from_do_set_mode(p))

    def handle_set_mode(self, now_s: float, base_mode: int, custom: int) -> int:
        """The SET_MODE message (ArduPilot ACKs it as command 11); returns MAV_RESULT."""
        if not int(base_mode) & 1:  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            return MAV_RESULT_DENIED
        return self._change_mode(
            now_s, *self.conventions.mode_from_set_mode(int(base_mode), int(custom))
        )

    def _change_mode(
        self, now_s: float, mode: FlightMode | None, number: int | None, label: str
    ) -> int:
        conv = self.conventions
        if mode is None:
            self._text(SEV_CRITICAL, f"Mode {label} not supported")
            return conv.unknown_mode_result
        if mode == self.mode and number == self.mode_number and not self.failsafe:
            return MAV_RESULT_ACCEPTED
        if self.crashed and self.armed:
            return conv.refused_result
        if (
            mode == FlightMode.OFFBOARD
            and conv.attitude_mode_needs_signal
            and not self.offboard_signal_at(now_s)
        ):
            self._text(SEV_CRITICAL, "Switching to Offboard is currently not available")
            return MAV_RESULT_TEMPORARILY_REJECTED
        if mode in MANUAL_MODES and self.armed and not self.manual_signal_at(now_s):
            self._text(SEV_CRITICAL, f"Switching to {MODE_NAMES[mode]}: no manual control")
            return conv.refused_result
        self._set_mode(mode, number=number)
        return MAV_RESULT_ACCEPTED
