"""The vehicle's commander: arming, modes, offboard signal, failsafes, landed state, LAND/HOLD.

Follows current PX4 commander rules where they matter at the MAVLink level:

- Arming (MAV_CMD_COMPONENT_ARM_DISARM, 400): param1 1 arm / 0 disarm (anything else DENIED),
  param2 21196 forces (skips the checks). Arming needs: landed, no crash, a mode that allows it
  (not LAND), the offboard signal in OFFBOARD, recent MANUAL_CONTROL in manual modes. A refused
  arm/disarm answers TEMPORARILY_REJECTED with a STATUSTEXT reason. Disarming in the air is refused
  unless forced or in a manual attitude mode (MANUAL/STABILIZED/ACRO).
- Offboard signal: present while the last *accepted* setpoint is younger than COM_OF_LOSS_T (sim
  time). Switching to OFFBOARD without it is TEMPORARILY_REJECTED (one setpoint before the switch
  suffices). Losing it in OFFBOARD runs COM_OBL_RC_ACT; we have no RC, so the manual-mode actions
  (0..2) fall back to HOLD as PX4 does without RC, 3 (Return) is flown as LAND, 4 LAND, 5 HOLD,
  6/7 cut the motors (disarm). The vehicle stays in the failsafe mode until a new mode command.
- Auto-disarm: after COM_DISARM_PRFLT s landed since arming without a take-off, and after
  COM_DISARM_LAND s landed after a flight; LAND mode disarms on touchdown.
- Crash (reported by the FDM's crash detector): disarm, STATUSTEXT "crash detected",
  system_status CRITICAL, arming refused until :meth:`Commander.reset`.

Everything runs on simulation time ``now_s``. :meth:`Commander.update` is called once per control
tick before :meth:`Commander.inner_loop_command`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from harness.autopilot.control import PositionController
from harness.autopilot.conventions import AutopilotConventions
from harness.autopilot.modes import MANUAL_MODES, MODE_NAMES, FlightMode
from harness.autopilot.params import (
    OBL_ACT_DISARM,
    OBL_ACT_LAND,
    OBL_ACT_RETURN,
    OBL_ACT_TERMINATE,
    ParameterTable,
)
from harness.autopilot.px4 import Px4Conventions
from harness.dynamics.frames import euler_from_quat
from harness.dynamics.state import (
    IDLE_COMMAND,
    AttitudeMode,
    InnerLoopCommand,
    VehicleState,
    YawMode,
    fast_constructor,
)

# MAV_RESULT
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

# MAV_LANDED_STATE
LANDED_UNDEFINED = 0
LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2
LANDED_TAKEOFF = 3
LANDED_LANDING = 4

# MAV_STATE
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5
MAV_STATE_POWEROFF = 7

# MAV_SEVERITY
SEV_EMERGENCY = 0
SEV_CRITICAL = 2
SEV_WARNING = 4
SEV_NOTICE = 5
SEV_INFO = 6

# MAV_CMD
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_SET_MODE = 176
CMD_COMPONENT_ARM_DISARM = 400
CMD_INJECT_FAILURE = 420
FORCE_MAGIC = 21196

# ATTITUDE_TARGET_TYPEMASK
TM_ROLL_RATE_IGNORE = 1
TM_PITCH_RATE_IGNORE = 2
TM_YAW_RATE_IGNORE = 4
TM_THROTTLE_IGNORE = 64
TM_ATTITUDE_IGNORE = 128

MAX_ROLLPITCH_RATE_RADPS = math.radians(220.0)  # PX4 MC_ROLLRATE_MAX / MC_PITCHRATE_MAX
MAX_YAW_RATE_RADPS = math.radians(200.0)  # PX4 MC_YAWRATE_MAX

# land detector hysteresis [s]
_LIFTOFF_TIME_S = 0.1
_TOUCHDOWN_TIME_S = 0.3


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """SET_ATTITUDE_TARGET content (MAVLink units: quaternion w,x,y,z; thrust 0..1; rad/s)."""

    quat_wxyz: tuple[float, float, float, float]
    body_rates_frd_radps: tuple[float, float, float]
    thrust_norm: float
    type_mask: int = 0
    time_boot_ms: int = 0


@dataclass(frozen=True, slots=True)
class ManualSetpoint:
    """MANUAL_CONTROL content normalised: x pitch, y roll, r yaw in [-1, 1], z throttle in [0, 1].

    ``x``: stick forward positive (nose down); ``y``: right positive; ``r``: yaw right positive.
    Axes the sender marked invalid (INT16_MAX) arrive as 0 (z as 0.5).
    """

    x: float
    y: float
    z: float
    r: float


def _finite(*values: float) -> bool:
    """Every value is finite (``map`` in C, no generator: this runs twice per control tick)."""
    return all(map(math.isfinite, values))


#: (type_mask bit, limit) of the body rates roll, pitch, yaw in SET_ATTITUDE_TARGET
_RATE_AXES = (
    (TM_ROLL_RATE_IGNORE, MAX_ROLLPITCH_RATE_RADPS),
    (TM_PITCH_RATE_IGNORE, MAX_ROLLPITCH_RATE_RADPS),
    (TM_YAW_RATE_IGNORE, MAX_YAW_RATE_RADPS),
)


#: every body rate ignored (what ``fly`` sends: attitude + thrust): the rate loop has no work
_ALL_RATES_IGNORE = TM_ROLL_RATE_IGNORE | TM_PITCH_RATE_IGNORE | TM_YAW_RATE_IGNORE

#: InnerLoopCommand by position, all nine fields (its frozen __init__ costs 2x; once a tick)
_new_command = fast_constructor(InnerLoopCommand)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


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


class Commander:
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
        self.controller = PositionController(params)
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
        self._target_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._target_yaw_rad = 0.0
        self._takeoff_z = -self.params["MIS_TAKEOFF_ALT"]
        self._need_target = True
        self._last_state: VehicleState | None = None
        self.controller.reset()
        self.controller.reset_integrator()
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
        return self.controller.hover_thrust_estimate

    def _text(self, severity: int, text: str) -> None:
        self.statustexts.append((severity, text[:50]))

    def pop_statustexts(self) -> list[tuple[int, str]]:
        out, self.statustexts = self.statustexts, []
        return out

    # ------------------------------------------------------------------ transitions
    def _set_mode(
        self, mode: FlightMode, failsafe: bool = False, number: int | None = None
    ) -> None:
        if mode != self.mode or number != self.mode_number:
            self.mode = mode
            self.mode_number = number
            self.change_seq += 1
        self.failsafe = failsafe
        self._need_target = True

    def _arm(self, now_s: float) -> None:
        self.armed = True
        self.takeoff_since_arm = False
        self._landed_since_s = now_s
        self._need_target = True
        self.controller.reset_integrator()
        st = self._last_state
        if st is not None:
            pos = st.pos_ned_m
            self.home_ned_m = (float(pos[0]), float(pos[1]), float(pos[2]))
            self.home_geo = (st.lat_deg, st.lon_deg, st.alt_msl_m)
        self.change_seq += 1

    def _disarm(self, reason: str, severity: int = SEV_INFO) -> None:
        if not self.armed:
            return
        self.armed = False
        self.failsafe = False if not self.crashed else self.failsafe
        self.change_seq += 1
        self._text(severity, reason)

    # ------------------------------------------------------------------ commands
    def handle_command(
        self, now_s: float, command_id: int, params7: tuple | list, state: VehicleState | None
    ) -> int:
        """Execute a COMMAND_LONG/COMMAND_INT addressed to the autopilot; returns MAV_RESULT.

        (REQUEST_MESSAGE and SET_MESSAGE_INTERVAL are handled by the MAVLink server.)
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
        if command_id == CMD_NAV_LAND:
            if self.crashed:
                return MAV_RESULT_TEMPORARILY_REJECTED
            self._set_mode(FlightMode.LAND)
            return MAV_RESULT_ACCEPTED
        if command_id == CMD_NAV_TAKEOFF:
            return self._cmd_takeoff(p)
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

    def _cmd_arm(self, now_s: float, p: list[float]) -> int:
        if not math.isfinite(p[0]) or p[0] not in (0.0, 1.0):
            return MAV_RESULT_DENIED
        force = math.isfinite(p[1]) and int(p[1]) == FORCE_MAGIC
        if p[0] == 1.0:
            if self.armed:
                return MAV_RESULT_ACCEPTED
            reason = None if force else self._arm_refusal(now_s)
            if reason is not None:
                self._text(SEV_CRITICAL, self.conventions.arm_denied_text(reason))
                return self.conventions.refused_result
            self._arm(now_s)
            self._text(SEV_INFO, "Armed by external command")
            return MAV_RESULT_ACCEPTED
        if not self.armed:
            return MAV_RESULT_ACCEPTED
        manual_att = self.mode in (FlightMode.MANUAL, FlightMode.STABILIZED, FlightMode.ACRO)
        if not (force or self.landed or manual_att):
            self._text(SEV_CRITICAL, "Disarming denied: not landed")
            return self.conventions.refused_result
        self._disarm("Disarmed by external command")
        return MAV_RESULT_ACCEPTED

    def _arm_refusal(self, now_s: float) -> str | None:
        prearm = self.conventions.prearm_failure(now_s, self)
        if prearm is not None:
            return prearm
        if self.crashed:
            return "crash detected"
        if not self.landed:
            return "vehicle not landed"
        if self.mode == FlightMode.LAND:
            return "mode not suitable for arming"
        if (
            self.mode == FlightMode.OFFBOARD
            and self.conventions.attitude_mode_needs_signal
            and not self.offboard_signal_at(now_s)
        ):
            return "offboard signal lost"
        if self.mode in MANUAL_MODES and not self.manual_signal_at(now_s):
            return "no manual control input"
        return None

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

    def _cmd_takeoff(self, p: list[float]) -> int:
        if self.crashed:
            return MAV_RESULT_TEMPORARILY_REJECTED
        st = self._last_state
        climb = self.params["MIS_TAKEOFF_ALT"]
        if math.isfinite(p[6]) and self.ground_alt_msl_m is not None:
            climb = _clamp(p[6] - self.ground_alt_msl_m, 0.5, 100.0)
        base_z = 0.0
        if self.home_ned_m is not None:
            base_z = self.home_ned_m[2]
        elif st is not None:
            base_z = float(st.pos_ned_m[2])
        self._set_mode(FlightMode.TAKEOFF)
        self._takeoff_z = base_z - climb
        return MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ setpoints
    def handle_setpoint(self, now_s: float, setpoint: AttitudeSetpoint | ManualSetpoint) -> bool:
        """Validate and store a setpoint; accepted attitude setpoints refresh the offboard signal.

        Non-finite fields or a degenerate quaternion: rejected (counted, no signal refresh).
        Thrust outside [0, 1] and rates beyond PX4's rate limits: clamped (counted).
        """
        if isinstance(setpoint, ManualSetpoint):
            return self._handle_manual(now_s, setpoint)
        sp = setpoint
        tm = int(sp.type_mask)
        w, x, y, z = sp.quat_wxyz
        rr, pr, yr = sp.body_rates_frd_radps
        use_att = not (tm & TM_ATTITUDE_IGNORE)
        use_thr = not (tm & TM_THROTTLE_IGNORE)
        clamped = False
        if use_att:
            if not _finite(w, x, y, z):
                self.stats.setpoints_rejected += 1
                return False
            n = math.sqrt(w * w + x * x + y * y + z * z)
            tol = self.conventions.quaternion_tolerance
            if n < 0.5 or n > 2.0 or (tol is not None and abs(n - 1.0) > tol):
                self.stats.setpoints_rejected += 1
                return False
            w, x, y, z = w / n, x / n, y / n, z / n
        rates = [0.0, 0.0, 0.0]
        # no rate loop when every rate is ignored (what fly sends); zip stops at the empty axes
        rate_axes = () if tm & _ALL_RATES_IGNORE == _ALL_RATES_IGNORE else _RATE_AXES
        for i, ((bit, lim), val) in enumerate(zip(rate_axes, (rr, pr, yr), strict=False)):
            if tm & bit:
                continue
            if not math.isfinite(val):
                self.stats.setpoints_rejected += 1
                return False
            if abs(val) > lim:
                clamped = True
                val = _clamp(val, -lim, lim)
            rates[i] = val
        thrust = self._offboard_thrust
        if use_thr:
            thrust = sp.thrust_norm
            if not math.isfinite(thrust):
                self.stats.setpoints_rejected += 1
                return False
            if thrust < 0.0 or thrust > 1.0:
                clamped = True
                thrust = _clamp(thrust, 0.0, 1.0)
        if use_att:
            roll, pitch, yaw = euler_from_quat(w, x, y, z)
            # roll, pitch, yaw, yaw rate, thrust, yaw mode, attitude mode, roll/pitch rate
            cmd = _new_command(
                roll, pitch, yaw, rates[2], thrust, YawMode.ANGLE, AttitudeMode.ANGLE, 0.0, 0.0
            )
        else:
            cmd = _new_command(
                0.0, 0.0, 0.0, rates[2], thrust, YawMode.RATE, AttitudeMode.BODY_RATE, rates[0],
                rates[1],
            )  # fmt: skip
        if clamped:
            self.stats.setpoints_clamped += 1
        self.stats.setpoints_accepted += 1
        self._offboard_thrust = thrust
        self._offboard_cmd = cmd
        self.last_setpoint_s = now_s
        return True

    def _handle_manual(self, now_s: float, sp: ManualSetpoint) -> bool:
        vals = (sp.x, sp.y, sp.z, sp.r)
        if not _finite(*vals):
            self.stats.setpoints_rejected += 1
            return False
        x, y, r = (_clamp(v, -1.0, 1.0) for v in (sp.x, sp.y, sp.r))
        z = _clamp(sp.z, 0.0, 1.0)
        if (x, y, z, r) != vals:
            self.stats.manual_clamped += 1
        self._manual = ManualSetpoint(x, y, z, r)
        self.last_manual_s = now_s
        self.stats.manual_accepted += 1
        return True

    # ------------------------------------------------------------------ per tick
    def update(self, now_s: float, state: VehicleState, crashed: bool) -> None:
        """Timers, land detector, crash handling and failsafes; call once per control tick."""
        dt = 0.0 if self._last_update_s is None else max(0.0, now_s - self._last_update_s)
        self._last_update_s = now_s
        self._now_s = now_s
        self._last_state = state
        if self.ground_alt_msl_m is None:
            self.ground_alt_msl_m = state.alt_msl_m + float(state.pos_ned_m[2])
        if self.home_ned_m is None:
            self.home_ned_m = (
                float(state.pos_ned_m[0]),
                float(state.pos_ned_m[1]),
                float(state.pos_ned_m[2]),
            )
            self.home_geo = (state.lat_deg, state.lon_deg, state.alt_msl_m)

        if crashed and not self.crashed:
            self.crashed = True
            self.failsafe = True
            self._text(SEV_EMERGENCY, "crash detected")
            self._disarm("Disarmed: crash detected", SEV_CRITICAL)
            self.change_seq += 1

        self._land_detector(now_s, dt, state)
        for severity, text in self.conventions.periodic_texts(now_s, self):
            self._text(severity, text)

        if not self.armed:
            return
        p = self.params
        conv = self.conventions
        fs = conv.gcs_failsafe(now_s, self)
        if fs is not None:
            self._text(SEV_CRITICAL, "GCS Failsafe")
            self._set_mode(fs[0], failsafe=True, number=fs[1])
        # offboard loss
        if (
            self.mode == FlightMode.OFFBOARD
            and conv.setpoint_loss_failsafe
            and not self.offboard_signal_at(now_s)
        ):
            self._offboard_failsafe()
            if not self.armed:
                return
        # manual control loss in manual modes (only matters in the air)
        if (
            self.mode in MANUAL_MODES
            and not self.landed
            and not self.manual_signal_at(now_s)
            and not self.failsafe
        ):
            act = int(p["NAV_RCL_ACT"])
            if act in (2, 3):
                self._text(SEV_CRITICAL, "Failsafe: manual control lost, landing")
                self._set_mode(FlightMode.LAND, failsafe=True)
            elif act == 1:
                self._text(SEV_CRITICAL, "Failsafe: manual control lost, holding")
                self._set_mode(FlightMode.HOLD, failsafe=True)
        # take-off complete -> HOLD (PX4 loiters after take-off)
        reached = float(state.pos_ned_m[2]) <= self._takeoff_z + 0.1
        if self.mode == FlightMode.TAKEOFF and not self.landed and reached:
            self._text(SEV_INFO, "Takeoff complete")
            self._set_mode(FlightMode.HOLD, number=self.mode_number)
        # auto-disarm
        if self.landed:
            landed_for = now_s - self._landed_since_s
            if self.mode == FlightMode.LAND and self.takeoff_since_arm:
                self._disarm("Landing detected, disarmed")
            elif not self.takeoff_since_arm:
                t = p["COM_DISARM_PRFLT"]
                if t > 0 and landed_for >= t:
                    self._disarm("Disarmed by auto preflight disarming")
            else:
                t = p["COM_DISARM_LAND"]
                if t > 0 and landed_for >= t:
                    self._disarm("Disarmed by landing")

    def _offboard_failsafe(self) -> None:
        act = int(self.params["COM_OBL_RC_ACT"])
        if act in (OBL_ACT_TERMINATE, OBL_ACT_DISARM):
            self._text(SEV_CRITICAL, "Failsafe: offboard lost, terminating")
            self._disarm("Disarmed: offboard lost", SEV_CRITICAL)
            self._set_mode(FlightMode.HOLD, failsafe=False)
            return
        if act in (OBL_ACT_LAND, OBL_ACT_RETURN):
            self._text(SEV_CRITICAL, "Failsafe: offboard lost, landing")
            self._set_mode(FlightMode.LAND, failsafe=True)
        else:  # position / altitude / manual without RC, or hold
            self._text(SEV_CRITICAL, "Failsafe: offboard lost, holding")
            self._set_mode(FlightMode.HOLD, failsafe=True)

    def _land_detector(self, now_s: float, dt: float, state: VehicleState) -> None:
        vz_ok = abs(float(state.vel_ned_mps[2])) < self.params["LNDMC_Z_VEL_MAX"]
        if state.on_ground and vz_ok:
            self._ground_time_s += dt
            self._air_time_s = 0.0
        elif not state.on_ground:
            self._air_time_s += dt
            self._ground_time_s = 0.0
        if self.landed:
            if self._air_time_s >= _LIFTOFF_TIME_S:
                self.landed = False
                if self.armed:
                    self.takeoff_since_arm = True
        elif self._ground_time_s >= _TOUCHDOWN_TIME_S or (not self.armed and state.on_ground):
            self.landed = True
            self._landed_since_s = now_s
            self._need_target = True
        if self.landed:
            self.landed_state = LANDED_ON_GROUND
        elif self.mode == FlightMode.TAKEOFF:
            self.landed_state = LANDED_TAKEOFF
        elif self.mode == FlightMode.LAND:
            self.landed_state = LANDED_LANDING
        else:
            self.landed_state = LANDED_IN_AIR

    # ------------------------------------------------------------------ output
    def inner_loop_command(self, now_s: float, state: VehicleState) -> InnerLoopCommand:
        """The command for the FDM this tick (always finite)."""
        if not self.armed:
            self.controller.reset()
            return IDLE_COMMAND
        mode = self.mode
        if mode == FlightMode.OFFBOARD:
            cmd = self.conventions.attitude_command(self, now_s, state)
        elif mode in (FlightMode.MANUAL, FlightMode.STABILIZED, FlightMode.ACRO):
            cmd = self._manual_command()
        else:
            cmd = self._auto_command(now_s, state)
        if not _finite(
            cmd.roll_rad,
            cmd.pitch_rad,
            cmd.yaw_rad,
            cmd.yaw_rate_radps,
            cmd.thrust_norm,
            cmd.roll_rate_radps,
            cmd.pitch_rate_radps,
        ):
            self.stats.nonfinite_output += 1
            return IDLE_COMMAND
        return cmd

    def _manual_thrust(self, z: float) -> float:
        p = self.params
        if z <= 0.02:
            return 0.0
        lo, hover, hi = p["MPC_THR_MIN"], self.hover_thrust_estimate, p["MPC_THR_MAX"]
        if z <= 0.5:
            return lo + (hover - lo) * z / 0.5
        return hover + (hi - hover) * (z - 0.5) / 0.5

    def _manual_command(self) -> InnerLoopCommand:
        m = self._manual
        if m is None:
            return IDLE_COMMAND
        p = self.params
        if self.mode == FlightMode.ACRO:
            return InnerLoopCommand(
                roll_rate_radps=m.y * MAX_ROLLPITCH_RATE_RADPS,
                pitch_rate_radps=m.x * MAX_ROLLPITCH_RATE_RADPS,
                yaw_rate_radps=m.r * MAX_YAW_RATE_RADPS,
                thrust_norm=self._manual_thrust(m.z),
                yaw_mode=YawMode.RATE,
                attitude_mode=AttitudeMode.BODY_RATE,
            )
        tilt = math.radians(p["MPC_MAN_TILT_MAX"])
        return InnerLoopCommand(
            roll_rad=m.y * tilt,
            pitch_rad=-m.x * tilt,
            yaw_rate_radps=m.r * math.radians(p["MPC_MAN_Y_MAX"]),
            thrust_norm=self._manual_thrust(m.z),
            yaw_mode=YawMode.RATE,
            attitude_mode=AttitudeMode.ANGLE,
        )

    def _auto_command(self, now_s: float, state: VehicleState) -> InnerLoopCommand:
        p = self.params
        mode = self.mode
        pos = state.pos_ned_m
        if self._need_target:
            self._target_ned_m = (float(pos[0]), float(pos[1]), float(pos[2]))
            self._target_yaw_rad = float(state.euler_rad[2])
            self._need_target = False
            self.controller.reset()
        tn, te, tz = self._target_ned_m
        if self.landed and mode in (FlightMode.HOLD, FlightMode.LAND):
            # on the ground: idle props (below the dead band), wait for auto-disarm
            self.controller.reset()
            return IDLE_COMMAND
        if mode == FlightMode.LAND:
            return self.controller.update(
                now_s,
                state,
                (tn, te, tz),
                self._target_yaw_rad,
                vel_ff_ned_mps=(0.0, 0.0, p["MPC_LAND_SPEED"]),
                hold_z=False,
            )
        if mode == FlightMode.TAKEOFF:
            return self.controller.update(
                now_s, state, (tn, te, self._takeoff_z), self._target_yaw_rad
            )
        if mode in (FlightMode.ALTCTL, FlightMode.POSCTL) and self._manual is not None:
            m = self._manual
            dz = m.z - 0.5
            dz = 0.0 if abs(dz) < 0.05 else dz
            vz = -dz * 2.0 * (p["MPC_Z_VEL_MAX_UP"] if dz > 0 else p["MPC_Z_VEL_MAX_DN"])
            yaw = float(state.euler_rad[2])
            vf, vr = m.x * p["MPC_XY_VEL_MAX"], m.y * p["MPC_XY_VEL_MAX"]
            vn = math.cos(yaw) * vf - math.sin(yaw) * vr
            ve = math.sin(yaw) * vf + math.cos(yaw) * vr
            dt_ahead = 0.0 if self.controller._last_t is None else now_s - self.controller._last_t
            if vz != 0.0:
                tz = float(pos[2])
            if vn != 0.0 or ve != 0.0:
                tn, te = float(pos[0]), float(pos[1])
            self._target_yaw_rad += m.r * math.radians(p["MPC_MAN_Y_MAX"]) * max(dt_ahead, 0.0)
            self._target_ned_m = (tn, te, tz)
            return self.controller.update(
                now_s,
                state,
                (tn, te, tz),
                self._target_yaw_rad,
                vel_ff_ned_mps=(vn, ve, vz),
                hold_xy=(vn == 0.0 and ve == 0.0),
                hold_z=(vz == 0.0),
            )
        # HOLD (and ALTCTL/POSCTL without sticks)
        return self.controller.update(now_s, state, (tn, te, tz), self._target_yaw_rad)
