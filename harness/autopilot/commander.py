"""The vehicle's commander: arming, modes, offboard signal, failsafes, landed state, LAND/HOLD.

Follows current PX4 commander rules where they matter at the MAVLink level:

- Arming (MAV_CMD_COMPONENT_ARM_DISARM, 400): param1 1 arm / 0 disarm (anything else DENIED),
  param2 21196 forces (skips the checks). Arming needs: landed, no crash, a mode that allows it
  (not LAND), the offboard signal in OFFBOARD, recent MANUAL_CONTROL in manual modes. A refused
  arm/disarm answers TEMPORARILY_REJECTED with a STATUSTEXT reason. Disarming in the air is refused
  unless forced or in a manual attitude mode (MANUAL/STABILIZED/ACRO).
- Offboard signal: present while the last *accepted* setpoint (attitude or position-type) is
  younger than COM_OF_LOSS_T (sim time). Switching to OFFBOARD without it is
  TEMPORARILY_REJECTED (one setpoint before the switch suffices). OFFBOARD flies the kind of
  setpoint that came last: SET_ATTITUDE_TARGET as the inner-loop command, SET_POSITION_TARGET_*
  through the position controller. Losing it in OFFBOARD runs COM_OBL_RC_ACT; we have no RC, so
  the manual-mode actions (0..2) fall back to HOLD as PX4 does without RC, 3 RTL, 4 LAND, 5 HOLD,
  6/7 cut the motors (disarm). The vehicle stays in the failsafe mode until a new mode command.
- Position-controlled modes (HOLD/goto, TAKEOFF, LAND, RTL, ORBIT, OFFBOARD with position
  targets, ALTCTL/POSCTL, ArduCopter's GUIDED) are one task each
  (:mod:`harness.autopilot.flight_modes`) flown by :class:`PositionControl`; the navigation
  commands are in :mod:`.nav_commands`, the position targets in :mod:`.position_targets`.
- Auto-disarm: after COM_DISARM_PRFLT s landed since arming without a take-off, and after
  COM_DISARM_LAND s landed after a flight; LAND and RTL disarm on touchdown.
- Crash (reported by the FDM's crash detector): disarm, STATUSTEXT "crash detected",
  system_status CRITICAL, arming refused until :meth:`Commander.reset`.

Everything runs on simulation time ``now_s``. :meth:`Commander.update` is called once per control
tick before :meth:`Commander.inner_loop_command`.

The rules live in mixins of :class:`Commander`: :mod:`.arming` (arming, failsafes, land
detector), :mod:`.mode_switching` (mode changes), :mod:`.mode_output` (what each mode flies)
and :mod:`.setpoint_input` (setpoint validation); the MAVLink numbers in :mod:`.mav_constants`.
Every name this module had before the split is still importable from here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from harness.autopilot.arming import _LIFTOFF_TIME_S, _TOUCHDOWN_TIME_S, ArmingAndFailsafes
from harness.autopilot.conventions import AutopilotConventions
from harness.autopilot.flight_modes import FlightTask
from harness.autopilot.mav_constants import (
    CMD_COMPONENT_ARM_DISARM,
    CMD_DO_SET_MODE,
    CMD_INJECT_FAILURE,
    CMD_NAV_LAND,
    CMD_NAV_TAKEOFF,
    FORCE_MAGIC,
    LANDED_IN_AIR,
    LANDED_LANDING,
    LANDED_ON_GROUND,
    LANDED_TAKEOFF,
    LANDED_UNDEFINED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_POWEROFF,
    MAV_STATE_STANDBY,
    MAX_ROLLPITCH_RATE_RADPS,
    MAX_YAW_RATE_RADPS,
    SEV_CRITICAL,
    SEV_EMERGENCY,
    SEV_INFO,
    SEV_NOTICE,
    SEV_WARNING,
    TM_ATTITUDE_IGNORE,
    TM_PITCH_RATE_IGNORE,
    TM_ROLL_RATE_IGNORE,
    TM_THROTTLE_IGNORE,
    TM_YAW_RATE_IGNORE,
)
from harness.autopilot.mode_output import ModeOutput
from harness.autopilot.mode_switching import ModeSwitching
from harness.autopilot.modes import FlightMode
from harness.autopilot.nav_commands import NAV_COMMANDS, NavigationCommands
from harness.autopilot.params import ParameterTable
from harness.autopilot.position_control import PositionControl
from harness.autopilot.position_targets import PositionTarget, PositionTargetInput
from harness.autopilot.px4 import Px4Conventions
from harness.autopilot.setpoint_input import (
    _ALL_RATES_IGNORE,
    _RATE_AXES,
    AttitudeSetpoint,
    ManualSetpoint,
    SetpointInput,
    _clamp,
    _finite,
    _new_command,
)
from harness.autopilot.trajectory import TrajectorySetpoint
from harness.dynamics.state import IDLE_COMMAND, InnerLoopCommand, VehicleState

#: re-exported: the server, the vehicle, tests and tools import these from here
__all__ = [
    "CMD_COMPONENT_ARM_DISARM", "CMD_DO_SET_MODE", "CMD_INJECT_FAILURE", "CMD_NAV_LAND",
    "CMD_NAV_TAKEOFF", "FORCE_MAGIC", "LANDED_IN_AIR", "LANDED_LANDING", "LANDED_ON_GROUND",
    "LANDED_TAKEOFF", "LANDED_UNDEFINED", "MAV_RESULT_ACCEPTED", "MAV_RESULT_DENIED",
    "MAV_RESULT_FAILED", "MAV_RESULT_TEMPORARILY_REJECTED", "MAV_RESULT_UNSUPPORTED",
    "MAV_STATE_ACTIVE", "MAV_STATE_CRITICAL", "MAV_STATE_POWEROFF", "MAV_STATE_STANDBY",
    "MAX_ROLLPITCH_RATE_RADPS", "MAX_YAW_RATE_RADPS", "SEV_CRITICAL", "SEV_EMERGENCY",
    "SEV_INFO", "SEV_NOTICE", "SEV_WARNING", "TM_ATTITUDE_IGNORE", "TM_PITCH_RATE_IGNORE",
    "TM_ROLL_RATE_IGNORE", "TM_THROTTLE_IGNORE", "TM_YAW_RATE_IGNORE",
    "_ALL_RATES_IGNORE", "_LIFTOFF_TIME_S", "_RATE_AXES", "_TOUCHDOWN_TIME_S",
    "AttitudeSetpoint", "Commander", "CommanderStats", "ManualSetpoint", "PositionTarget",
    "_clamp", "_finite", "_new_command",
]  # fmt: skip


@dataclass
class CommanderStats:
    setpoints_accepted: int = 0
    setpoints_rejected: int = 0
    setpoints_clamped: int = 0
    manual_accepted: int = 0
    manual_clamped: int = 0
    commands: int = 0
    unsupported_commands: int = 0
    nonfinite_output: int = 0
    extra: dict = field(default_factory=dict)


class Commander(
    ArmingAndFailsafes,
    ModeSwitching,
    ModeOutput,
    SetpointInput,
    PositionTargetInput,
    NavigationCommands,
):
    """PX4-like commander on simulation time (see the module docstring for the rules)."""

    def __init__(
        self,
        params: ParameterTable,
        initial_mode: FlightMode | None = None,
        conventions: AutopilotConventions | None = None,
    ) -> None:
        #: PX4 or ArduPilot dialect (modes, arming results, setpoint semantics, failsafes)
        self.conventions = conventions if conventions is not None else Px4Conventions()
        if initial_mode is None:
            initial_mode = self.conventions.initial_mode
        self.params = params
        #: the position controller every position-controlled mode flies with
        self.position_control = PositionControl(params)
        self.stats = CommanderStats()
        #: (severity, text) STATUSTEXTs waiting to be sent; the server drains it.
        self.statustexts: list[tuple[int, str]] = []
        #: Incremented on every arm/disarm/mode change (the server sends a HEARTBEAT at once).
        self.change_seq = 0
        #: Optional hook for MAV_CMD_INJECT_FAILURE: f(unit, type, instance) -> MAV_RESULT.
        self.failure_injection_handler = None
        self._initial_mode = initial_mode
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Back to boot state: disarmed, initial mode, no crash, no setpoints."""
        self.armed = False
        self.mode = self._initial_mode
        #: The dialect's mode number the GCS last asked for (ArduPilot), None = canonical
        self.mode_number: int | None = None
        self.crashed = False
        self.failsafe = False
        #: the simulation is ending: HEARTBEAT says MAV_STATE_POWEROFF (see :meth:`power_off`)
        self.powering_off = False
        self.landed = True
        self.landed_state = LANDED_ON_GROUND
        self.home_ned_m: tuple[float, float, float] | None = None
        self.home_geo: tuple[float, float, float] | None = None  # lat, lon, alt_msl
        self.ground_alt_msl_m: float | None = None
        self.takeoff_since_arm = False
        self.last_setpoint_s = -math.inf
        self.last_manual_s = -math.inf
        self._offboard_cmd: InnerLoopCommand = IDLE_COMMAND
        self._offboard_thrust = 0.0
        self._manual: ManualSetpoint | None = None
        self._now_s = 0.0
        self._last_update_s: float | None = None
        self._air_time_s = 0.0
        self._ground_time_s = 0.0
        self._landed_since_s = 0.0
        self._need_target = True
        self._last_state: VehicleState | None = None
        #: the position-controlled mode's task (None: made on the next tick, see ModeOutput)
        self.task: FlightTask | None = None
        #: the last accepted position-type target (local NED) and when it came (sim time)
        self.trajectory_target: TrajectorySetpoint | None = None
        self.trajectory_target_s: float | None = None
        #: OFFBOARD flies position-type targets (True) or attitude setpoints (False)
        self._offboard_trajectory = False
        #: the auto modes' cruise speed set by DO_CHANGE_SPEED / DO_REPOSITION (None: default)
        self.cruise_speed_mps: float | None = None
        self._target_text: tuple[str | None, float] = (None, -math.inf)
        self.position_control.reset()
        self.position_control.reset_integrator()
        self.change_seq += 1

    def offboard_signal_at(self, now_s: float) -> bool:
        return (now_s - self.last_setpoint_s) < self.params["COM_OF_LOSS_T"]

    def manual_signal_at(self, now_s: float) -> bool:
        return (now_s - self.last_manual_s) < self.params["COM_RC_LOSS_T"]

    def power_off(self) -> None:
        """The vehicle is about to stop (end of the simulated run, Ctrl-C): from now on the
        HEARTBEAT reports MAV_STATE_POWEROFF, as PX4 does once a shutdown has begun, so that a
        client can end its session at once instead of waiting for a link-loss timeout."""
        if not self.powering_off:
            self.powering_off = True
            self.change_seq += 1

    @property
    def system_status(self) -> int:
        if self.powering_off:
            return MAV_STATE_POWEROFF
        if self.crashed or self.failsafe:
            return MAV_STATE_CRITICAL
        return MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY

    @property
    def armable(self) -> bool:
        """What PREARM_CHECK in SYS_STATUS reports (checks that do not depend on the command)."""
        if self.conventions.prearm_failure(self._now_s, self) is not None:
            return False
        return not self.crashed and self.landed and self.mode != FlightMode.LAND

    @property
    def hover_thrust_estimate(self) -> float:
        return self.position_control.hover_thrust_estimate

    @property
    def manual_input(self) -> ManualSetpoint | None:
        """The last MANUAL_CONTROL sticks (None before any)."""
        return self._manual

    def flown_setpoint(self) -> TrajectorySetpoint | None:
        """What the position controller flew last tick (POSITION_TARGET_LOCAL_NED), or None
        when it is not flying (disarmed, attitude setpoints, manual attitude modes)."""
        if not self.armed or self.task is None:
            return None
        if self.mode == FlightMode.OFFBOARD and not self._offboard_trajectory:
            return None
        return self.position_control.last_setpoint

    def goal_ned_m(self) -> tuple[float, float, float] | None:
        """Where the position-controlled mode is going (POSITION_TARGET_GLOBAL_INT), falling
        back to what was flown last tick; None when the position controller is not flying."""
        sp = self.flown_setpoint()
        if sp is None:
            return None
        assert self.task is not None
        goal = self.task.goal_ned_m()
        return goal if goal is not None else sp.pos_ned_m

    def orbit_status(self) -> dict | None:
        """The orbit being flown (ORBIT_EXECUTION_STATUS): radius, centre, height; else None."""
        if self.mode != FlightMode.ORBIT or self.task is None or not self.armed:
            return None
        return self.task.status() or None

    def _use_trajectory_setpoints(self, trajectory: bool) -> None:
        """OFFBOARD follows the kind of setpoint that came last; a switch to position-type
        targets in OFFBOARD starts its task afresh."""
        if trajectory != self._offboard_trajectory:
            self._offboard_trajectory = trajectory
            if trajectory and self.mode == FlightMode.OFFBOARD:
                self.task = None
                self._need_target = True

    def _text(self, severity: int, text: str) -> None:
        self.statustexts.append((severity, text[:50]))

    def pop_statustexts(self) -> list[tuple[int, str]]:
        out, self.statustexts = self.statustexts, []
        return out

    # ------------------------------------------------------------------ commands
    def handle_command(
        self,
        now_s: float,
        command_id: int,
        params7: tuple | list,
        state: VehicleState | None,
        frame: int | None = None,
    ) -> int:
        """Execute a COMMAND_LONG/COMMAND_INT addressed to the autopilot; returns MAV_RESULT.

        ``frame``: COMMAND_INT's coordinate frame (params 5-7 already converted to degrees and
        metres), None for COMMAND_LONG. (REQUEST_MESSAGE and SET_MESSAGE_INTERVAL are handled
        by the MAVLink server.)
        """
        self.stats.commands += 1
        if state is not None:
            self._last_state = state
        p = [float(v) if v is not None else math.nan for v in params7]
        p += [math.nan] * (7 - len(p))
        if command_id == CMD_COMPONENT_ARM_DISARM:
            return self._cmd_arm(now_s, p)
        if command_id == CMD_DO_SET_MODE:
            return self._cmd_set_mode(now_s, p)
        if command_id in NAV_COMMANDS:
            return self._nav_command(now_s, command_id, p, frame)
        if command_id == CMD_INJECT_FAILURE:
            if self.params["SYS_FAILURE_EN"] < 1:
                self._text(SEV_WARNING, "Failure injection disabled (SYS_FAILURE_EN)")
                return MAV_RESULT_DENIED
            if self.failure_injection_handler is None or not _finite(p[0], p[1]):
                return MAV_RESULT_UNSUPPORTED
            inst = int(p[2]) if math.isfinite(p[2]) else 0
            return int(self.failure_injection_handler(int(p[0]), int(p[1]), inst))
        self.stats.unsupported_commands += 1
        return MAV_RESULT_UNSUPPORTED
