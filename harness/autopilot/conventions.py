"""Autopilot conventions of the simulated vehicle: what differs between PX4 and ArduPilot.

The commander, the MAVLink server and the telemetry scheduler ask one
:class:`AutopilotConventions` object (``commander.conventions``) for everything that is
dialect-specific: HEARTBEAT identity and mode encoding, how DO_SET_MODE / SET_MODE are read, which
mode flies SET_ATTITUDE_TARGET and how its thrust is interpreted, pre-arm checks, failure results,
default streams and the parameter wire encoding. Flight physics and the internal modes
(:class:`~harness.autopilot.modes.FlightMode`) are shared. A third autopilot is one new subclass
plus an entry in :func:`harness.autopilot.dialects.conventions_for`.

This module is the interface and the data both dialects read (MAV_MODE_FLAG bits, PX4's
base_mode table); it imports no dialect. PX4's conventions live in :mod:`harness.autopilot.px4`,
ArduCopter's in :mod:`harness.autopilot.ardupilot`; the commander depends on this interface only.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

from harness.autopilot.modes import MODE_NAMES, FlightMode
from harness.autopilot.params import ParamSpec
from harness.autopilot.position_targets import PositionTarget, to_local

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.autopilot.flight_modes.base import FlightTask
    from harness.autopilot.trajectory import TrajectorySetpoint
    from harness.dynamics.state import InnerLoopCommand, VehicleState

MAV_AUTOPILOT_PX4 = 12
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_RESULT_TEMPORARILY_REJECTED = 1

# MAV_MODE_FLAG bits of HEARTBEAT.base_mode (the one definition; ardupilot and telemetry use it)
MODE_FLAG_CUSTOM = 1
MODE_FLAG_AUTO = 4
MODE_FLAG_GUIDED = 8
MODE_FLAG_STABILIZE = 16
MODE_FLAG_MANUAL_INPUT = 64
MODE_FLAG_SAFETY_ARMED = 128
_PX4_MANUAL_FLAGS = MODE_FLAG_CUSTOM | MODE_FLAG_MANUAL_INPUT | MODE_FLAG_STABILIZE
_PX4_AUTO_FLAGS = MODE_FLAG_CUSTOM | MODE_FLAG_AUTO | MODE_FLAG_GUIDED | MODE_FLAG_STABILIZE
_PX4_BASE_FLAGS: dict[FlightMode, int] = {
    FlightMode.MANUAL: _PX4_MANUAL_FLAGS,
    FlightMode.STABILIZED: _PX4_MANUAL_FLAGS,
    FlightMode.ACRO: MODE_FLAG_CUSTOM | MODE_FLAG_MANUAL_INPUT,
    FlightMode.ALTCTL: _PX4_MANUAL_FLAGS,
    FlightMode.POSCTL: _PX4_MANUAL_FLAGS,
    FlightMode.OFFBOARD: _PX4_AUTO_FLAGS,
    FlightMode.HOLD: _PX4_AUTO_FLAGS,
    FlightMode.LAND: _PX4_AUTO_FLAGS,
    FlightMode.TAKEOFF: _PX4_AUTO_FLAGS,
    FlightMode.RTL: _PX4_AUTO_FLAGS,
    FlightMode.ORBIT: _PX4_MANUAL_FLAGS | MODE_FLAG_GUIDED,
    FlightMode.GUIDED: _PX4_AUTO_FLAGS,
}


class AutopilotConventions:
    """Interface (with PX4 defaults where PX4 is the natural base). Stateless except for what
    a subclass keeps about the pre-arm report schedule."""

    name = "?"
    mav_autopilot = 0
    #: MAVLink parameter values of INT32 parameters: bytewise (PX4) or C cast to float (ArduPilot)
    param_bytewise = True
    #: COMMAND_ACK result of a refused arm / mode change
    refused_result = MAV_RESULT_TEMPORARILY_REJECTED
    #: COMMAND_ACK result of a mode the vehicle does not have
    unknown_mode_result = 2  # MAV_RESULT_DENIED
    #: Switching to the attitude-control mode needs a live setpoint stream (PX4 offboard rule)
    attitude_mode_needs_signal = True
    #: Losing the setpoint stream in the attitude mode triggers the COM_OBL_RC_ACT failsafe (PX4)
    setpoint_loss_failsafe = True
    #: Telemetry streams flow without being asked for (PX4); ArduCopter waits for requests
    streams_by_default = True
    #: Mode after boot
    initial_mode = FlightMode.HOLD
    #: REQUEST_DATA_STREAM groups (MAV_DATA_STREAM id -> message ids); PX4 has none
    data_streams: ClassVar[dict[int, tuple[int, ...]]] = {}

    # -- identity and modes -----------------------------------------------------------------
    def custom_mode(self, mode: FlightMode, number: int | None) -> int:
        """HEARTBEAT.custom_mode of ``mode``; ``number``: the mode number last asked for."""
        raise NotImplementedError

    def base_mode(self, mode: FlightMode, number: int | None = None) -> int:
        return _PX4_BASE_FLAGS[mode]

    def mode_name(self, mode: FlightMode, number: int | None) -> str:
        return MODE_NAMES[mode]

    def mode_from_do_set_mode(self, p: list[float]) -> tuple[FlightMode | None, int | None, str]:
        """DO_SET_MODE params -> (internal mode or None, the dialect's mode number, label)."""
        raise NotImplementedError

    def mode_from_set_mode(
        self, base_mode: int, custom: int
    ) -> tuple[FlightMode | None, int | None, str]:
        """SET_MODE message -> same as :meth:`mode_from_do_set_mode`."""
        raise NotImplementedError

    #: SET_ATTITUDE_TARGET quaternions further than this from unit length are refused
    #: (ArduCopter: 1e-3); None: any in [0.5, 2] is normalised (PX4's attitude controller
    #: normalises what it is given)
    quaternion_tolerance: float | None = None

    # -- input the real autopilot refuses or aborts on ----------------------------------------
    def command_input_problem(self, command_id: int, params: list[float]) -> str | None:
        """Why the real autopilot would not take this COMMAND_LONG/INT's params (refused with
        MAV_RESULT_DENIED and this text), or None. PX4 reads NaN as "unset" and survives it."""
        return None

    # -- parameters and streams -------------------------------------------------------------
    def extra_params(self) -> list[ParamSpec]:
        return []

    def default_intervals(self, px4_defaults: dict[int, float | None]) -> dict[int, float | None]:
        return dict(px4_defaults)

    # -- arming -----------------------------------------------------------------------------
    def prearm_failure(self, now_s: float, commander: Commander) -> str | None:
        """A pre-arm check that fails now (reported in SYS_STATUS PREARM_CHECK), or None."""
        return None

    def arm_denied_text(self, reason: str) -> str:
        return "Arming denied: " + reason

    def periodic_texts(self, now_s: float, commander: Commander) -> list[tuple[int, str]]:
        """STATUSTEXTs the autopilot sends on its own each tick (e.g. pre-arm reports)."""
        return []

    # -- setpoints --------------------------------------------------------------------------
    def thrust_is_raw(self, params) -> bool:
        return True

    def attitude_command(
        self, commander: Commander, now_s: float, state: VehicleState
    ) -> InnerLoopCommand:
        """What the attitude-control mode flies this tick (PX4: the last setpoint as is)."""
        return commander._offboard_cmd

    # -- position control: commands, targets, tasks -------------------------------------------
    #: mode number reported during a take-off (None: the canonical one)
    takeoff_mode_number: int | None = None

    def nav_command(
        self, commander: Commander, now_s: float, command_id: int, params: list[float], frame
    ) -> int | None:
        """A navigation command answered the dialect's own way (MAV_RESULT), or None for the
        PX4 answer (:mod:`harness.autopilot.nav_commands`). ``frame``: COMMAND_INT's frame,
        None for COMMAND_LONG."""
        return None

    def command_int_position(self, frame: int, x: int, y: int, z: float) -> tuple[float, ...]:
        """COMMAND_INT's x, y, z as param 5, 6, 7. PX4 reads x/y as degrees * 1e7 whatever the
        frame (INT32_MAX for both: unset, NaN) and z as given."""
        if x == 2**31 - 1 and y == 2**31 - 1:
            return math.nan, math.nan, float(z)
        return x * 1e-7, y * 1e-7, float(z)

    #: STATUSTEXT for a refused position target (PX4's mavlink_log_critical); ArduCopter is silent
    text_target_refusals = True

    def read_position_target(
        self,
        target: PositionTarget,
        state: VehicleState,
        home_ned_m: tuple[float, float, float] | None,
        home_alt_msl_m: float | None,
        ground_alt_msl_m: float | None,
    ) -> tuple[TrajectorySetpoint | None, str | None]:
        """SET_POSITION_TARGET_* as the dialect reads it: (local setpoint, None) or (None, why)."""
        return to_local(target, state, home_ned_m, home_alt_msl_m, ground_alt_msl_m)

    def position_target_refusal(self, commander: Commander) -> str | None:
        """Why a SET_POSITION_TARGET_* is not taken in the current state, or None (PX4 takes
        them in every mode: they keep the offboard signal alive)."""
        return None

    def task_for(self, commander: Commander) -> FlightTask | None:
        """The dialect's own task for ``commander.mode`` entered by a mode change, or None."""
        return None

    def after_takeoff(self, commander: Commander) -> tuple[FlightMode, int | None]:
        """The mode a completed take-off continues in (PX4: AUTO.LOITER at the take-off
        altitude, which :meth:`Commander.update` gives it)."""
        return FlightMode.HOLD, None

    # -- failsafes --------------------------------------------------------------------------
    def on_heartbeat(self, now_s: float, src_system: int, params) -> None:
        """A HEARTBEAT from another system arrived (GCS failsafe bookkeeping)."""

    def gcs_failsafe(
        self, now_s: float, commander: Commander
    ) -> tuple[FlightMode, int | None] | None:
        """A mode to switch to because the ground station was lost, or None."""
        return None
