"""One module per position-controlled mode, as PX4 (flight tasks, navigator modes) and
ArduCopter (``mode_*.cpp``) keep them: :mod:`.hold` (loiter, goto, brake), :mod:`.takeoff`,
:mod:`.land`, :mod:`.rtl`, :mod:`.orbit`, :mod:`.offboard` (position/velocity targets),
:mod:`.manual_position` (ALTCTL/POSCTL sticks); :mod:`.base` is their interface.

:func:`default_task` is the task a mode flies when it is entered without a command that gave it
its own (a DO_SET_MODE, a failsafe).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from harness.autopilot.flight_modes.base import FlightTask
from harness.autopilot.flight_modes.hold import Hold
from harness.autopilot.flight_modes.land import Land
from harness.autopilot.flight_modes.manual_position import ManualPosition
from harness.autopilot.flight_modes.offboard import OffboardTrajectory
from harness.autopilot.flight_modes.orbit import Orbit
from harness.autopilot.flight_modes.rtl import ReturnToLaunch
from harness.autopilot.flight_modes.takeoff import Takeoff
from harness.autopilot.modes import FlightMode

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander

__all__ = [
    "FlightTask", "Hold", "Land", "ManualPosition", "OffboardTrajectory", "Orbit",
    "ReturnToLaunch", "Takeoff", "default_task", "hold_task",
]  # fmt: skip


def default_task(c: Commander) -> FlightTask:
    """The task ``c.mode`` flies by default (the dialect may supply its own, e.g. ArduCopter's
    RTL settings or its GUIDED timeout)."""
    own = c.conventions.task_for(c)
    if own is not None:
        return own
    mode = c.mode
    if mode == FlightMode.LAND:
        return Land()
    if mode == FlightMode.TAKEOFF:
        base = c.home_ned_m[2] if c.home_ned_m is not None else 0.0
        return Takeoff(base - c.params["MIS_TAKEOFF_ALT"])
    if mode == FlightMode.RTL:
        return ReturnToLaunch()
    if mode == FlightMode.ORBIT:
        return Orbit(None, float("nan"), float("nan"), float("nan"), 0)
    if mode in (FlightMode.OFFBOARD, FlightMode.GUIDED):
        return OffboardTrajectory()
    if mode in (FlightMode.ALTCTL, FlightMode.POSCTL):
        return ManualPosition()
    return Hold()


def hold_task(c: Commander, target_ned_m: tuple[float, float, float]) -> FlightTask:
    """The task that holds ``target_ned_m`` (NaN components: where the vehicle is) in
    ``c.mode``: HOLD's, or GUIDED's without a target yet (after a take-off)."""
    if c.mode in (FlightMode.OFFBOARD, FlightMode.GUIDED):
        task = default_task(c)
        if isinstance(task, OffboardTrajectory):
            task.hold_request = target_ned_m
            return task
    return Hold(target_ned_m)
