"""Autopilot flavours: the conventions that differ between PX4, ArduPilot, ... behind one interface.

The session (``controllers.link.session``) only talks to :class:`AutopilotFlavor`; adding an
autopilot is one new subclass registered in :data:`FLAVORS` (keyed by HEARTBEAT.autopilot).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

from link_protocol.modes import (
    AC_GUIDED_NOGPS,
    AC_LAND,
    ARDUCOPTER_MODE_NAMES,
    PX4_AUTO_SUB_NAMES,
    PX4_MAIN_NAMES,
    Px4AutoSubMode,
    Px4MainMode,
    split_px4_custom_mode,
)

from ..policies.base import ThrustModel
from .connection import mavlink
from .params import ParamReader

NAN = float("nan")
#: Our simulator's dead-band edge (``sitl vehicle``, both flavours); real autopilots map thrust
#: themselves and have no such parameter, so its absence means "no dead band".
DEADBAND_PARAM = "SIM_THR_DEADBAND"


@dataclass(frozen=True, slots=True)
class CommandSpec:
    """One COMMAND_LONG to send: id, the seven params, and a short name for log lines."""

    command_id: int
    params: tuple[float, float, float, float, float, float, float]
    name: str


def _params(*p: float) -> tuple[float, float, float, float, float, float, float]:
    """Seven COMMAND_LONG params, the unused ones 0. Never NaN unless the command gives NaN a
    meaning the autopilot honours ("current position" in PX4's NAV_LAND): ArduPilot's SITL traps
    floating-point exceptions and aborts on a NaN it computes on (an arm with NaN in params 2-7
    killed it), and MAVProxy and QGroundControl send 0 there."""
    full = list(p) + [0.0] * (7 - len(p))
    return tuple(full)  # type: ignore[return-value]


# Messages the session needs, and the rate class of each: "control" = the control rate (one
# controller step per LOCAL_POSITION_NED), otherwise a fixed rate in Hz.
STREAMS: tuple[tuple[int, str, float | None], ...] = (
    # ATTITUDE rather than ATTITUDE_QUATERNION: both carry the attitude and body rates, ATTITUDE
    # is what PX4 and ArduPilot stream by default, and one fewer message per step is ~10 us.
    (mavlink.MAVLINK_MSG_ID_ATTITUDE, "ATTITUDE", None),
    (mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, "HIGHRES_IMU", None),
    (mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR, "DISTANCE_SENSOR", None),
    (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, "LOCAL_POSITION_NED", None),
    (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, "EXTENDED_SYS_STATE", 5.0),
    (mavlink.MAVLINK_MSG_ID_SYS_STATUS, "SYS_STATUS", 2.0),
)


def interval_us(rate_hz: float) -> float:
    """SET_MESSAGE_INTERVAL interval for a rate, rounded *down* so a vehicle ticking at exactly
    ``rate_hz`` finds the message due on every tick."""
    return float(math.floor(1e6 / rate_hz))


class AutopilotFlavor(ABC):
    """What the link layer needs to know about one autopilot family.

    Stateless apart from the parameters it reads before arming (:class:`ParamReader`: the
    requests go out through :meth:`outgoing` once per step, on vehicle time, the answers come
    in through :meth:`on_param_value`): the hover thrust for :meth:`thrust_model`, and whatever a
    flavour's own pre-flight checks need.
    """

    name: str = "?"
    #: Select the attitude-control mode before arming (ArduPilot GUIDED_NOGPS), instead of
    #: arming first and switching once setpoints flow (PX4 OFFBOARD needs the stream first).
    mode_before_arm: bool = False
    #: The autopilot streams telemetry without being asked (PX4); ArduCopter sends nothing but
    #: HEARTBEAT until each message is requested.
    streams_by_default: bool = True
    #: What the autopilot does when our setpoints stop (printed on link loss / at start).
    failsafe_note: str = "the autopilot's failsafe takes over"
    #: The user allowed ``fly`` to change autopilot parameters (``--allow-param-write``).
    allow_param_write: bool = False
    #: PARAM_VALUE packs integer types bytewise (PX4).
    param_bytewise: bool = False
    #: The autopilot's hover thrust parameter (0..1), the feed-forward of :meth:`thrust_model`.
    HOVER_PARAM: str = ""
    #: Parameters without which ``fly`` refuses to fly.
    REQUIRED_PARAMS: tuple[str, ...] = ()
    #: Parameters read for the log, where the autopilot has them.
    OPTIONAL_PARAMS: tuple[str, ...] = ()

    def __init__(self) -> None:
        names = (*self.REQUIRED_PARAMS, self.HOVER_PARAM, DEADBAND_PARAM, *self.OPTIONAL_PARAMS)
        self.params = ParamReader([n for n in names if n], bytewise=self.param_bytewise)
        self._notes: list[str] = []

    def bind(self, target_system: int, target_component: int) -> None:
        """The autopilot's ids, once its first HEARTBEAT arrived."""
        self.target_system = target_system
        self.target_component = target_component

    def stream_requests(self, control_rate_hz: float) -> list[CommandSpec]:
        """SET_MESSAGE_INTERVAL (511) for every stream the session needs."""
        out = []
        for msg_id, msg_name, rate in STREAMS:
            hz = control_rate_hz if rate is None else rate
            out.append(
                CommandSpec(
                    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                    _params(msg_id, interval_us(hz)),
                    f"SET_MESSAGE_INTERVAL {msg_name} {hz:g} Hz",
                )
            )
        return out

    def arm_command(self) -> CommandSpec:
        return CommandSpec(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, _params(1.0), "ARM")

    def disarm_command(self) -> CommandSpec:
        return CommandSpec(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, _params(0.0), "DISARM")

    @abstractmethod
    def attitude_mode_command(self) -> CommandSpec:
        """The command that puts the vehicle into external attitude+thrust control."""

    @abstractmethod
    def land_commands(self) -> list[CommandSpec]:
        """Ways to make the vehicle land, tried in order until one is accepted."""

    @abstractmethod
    def mode_name(self, custom_mode: int) -> str:
        """Human-readable mode from HEARTBEAT.custom_mode."""

    @abstractmethod
    def is_attitude_mode(self, custom_mode: int) -> bool:
        """True when HEARTBEAT.custom_mode is the external attitude-control mode."""

    @abstractmethod
    def is_landing_mode(self, custom_mode: int) -> bool:
        """True when HEARTBEAT.custom_mode is the autopilot's own landing mode."""

    # -- parameters
    def on_param_value(self, msg) -> None:
        """A PARAM_VALUE from the autopilot (every one: also the broadcast after a change)."""
        got = self.params.on_param_value(msg)
        if got is not None:
            self._on_param(*got)

    def _on_param(self, name: str, value: float, first: bool) -> None:
        """One of our parameters arrived (``first``: its first value)."""
        if first and name == self.HOVER_PARAM:
            self._notes.append(f"{name} = {value:g}: hover thrust feed-forward")
        elif first and name == DEADBAND_PARAM:
            self._notes.append(f"{name} = {value:g}: thrust dead band (simulated airframe)")

    def thrust_model(self) -> ThrustModel | None:
        """What the autopilot reported about its thrust, or None (policies keep their own)."""
        hover = self.params.values.get(self.HOVER_PARAM)
        if hover is None:
            return None
        idle = self.params.values.get(DEADBAND_PARAM)
        source = f"{self.HOVER_PARAM} {hover:g}" + (
            f" and {DEADBAND_PARAM} {idle:g}" if idle is not None else " (no dead band)"
        )
        try:
            return ThrustModel(hover_norm=hover, idle_norm=idle or 0.0, source=source)
        except ValueError as exc:
            self._notes.append(f"warning: ignoring the autopilot's thrust numbers ({exc})")
            return None

    def preflight_problem(self) -> str | None:
        """A reason not to fly yet with this autopilot (None = fine). Checked before arming."""
        log_only = self.OPTIONAL_PARAMS
        pending = [n for n in self.params.pending() if n not in log_only]
        if pending:
            return f"waiting for parameters {', '.join(pending)} (PARAM_REQUEST_READ)"
        return None

    def refusal(self) -> str | None:
        """A reason never to fly with this autopilot as configured (exit 1 at once), or None."""
        for name in self.REQUIRED_PARAMS:
            if self.params.given_up(name):
                n = self.params.attempts_made(name)
                return (
                    f"no PARAM_VALUE for {name} after {n} requests: {self._why_required(name)}; "
                    "refusing to fly"
                )
        return None

    def _why_required(self, name: str) -> str:
        return f"{self.name} needs {name}"

    def thrust_is_raw(self) -> bool:
        """SET_ATTITUDE_TARGET.thrust is raw collective 0..1 (not a climb-rate demand)."""
        return True

    def outgoing(self, t_s: float) -> list[tuple[str, tuple]]:
        """Extra messages to send this step as ``(pymavlink *_send method name, args)``."""
        return self.params.request_messages(t_s, self.target_system, self.target_component)

    def pop_notes(self) -> list[str]:
        """Log lines the flavour wants printed (e.g. parameter values it read)."""
        out, self._notes = self._notes, []
        return out

    def arm_retryable(self, result: int | None) -> bool:
        """An arm refusal with this MAV_RESULT is worth retrying (pre-arm checks may pass)."""
        return result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED

    def is_prearm_text(self, text: str) -> bool:
        """A STATUSTEXT that explains why the vehicle is not ready to arm."""
        return text.startswith(("Preflight Fail", "Arming denied"))


# PX4: custom_mode = main_mode << 16 | sub_mode << 24
PX4_MAIN = PX4_MAIN_NAMES
PX4_AUTO_SUB = PX4_AUTO_SUB_NAMES
PX4_MAIN_OFFBOARD = int(Px4MainMode.OFFBOARD)
PX4_MAIN_AUTO = int(Px4MainMode.AUTO)
PX4_SUB_LAND = int(Px4AutoSubMode.LAND)


class Px4Flavor(AutopilotFlavor):
    """PX4: OFFBOARD via DO_SET_MODE (1, 6), landing via NAV_LAND or AUTO.LAND."""

    name = "PX4"
    failsafe_note = "PX4's offboard-loss failsafe (COM_OBL_RC_ACT after COM_OF_LOSS_T) takes over"
    param_bytewise = True
    HOVER_PARAM = "MPC_THR_HOVER"

    def attitude_mode_command(self) -> CommandSpec:
        return CommandSpec(
            mavlink.MAV_CMD_DO_SET_MODE,
            _params(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_OFFBOARD, 0),
            "DO_SET_MODE OFFBOARD",
        )

    def land_commands(self) -> list[CommandSpec]:
        return [
            # NaN yaw and position: "where you are", as MAVSDK's land() sends it to PX4
            CommandSpec(mavlink.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, NAN, NAN, NAN, NAN), "NAV_LAND"),
            CommandSpec(
                mavlink.MAV_CMD_DO_SET_MODE,
                _params(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_AUTO, PX4_SUB_LAND),
                "DO_SET_MODE AUTO.LAND",
            ),
        ]

    def mode_name(self, custom_mode: int) -> str:
        main, sub = split_px4_custom_mode(custom_mode)
        name = PX4_MAIN.get(main, f"MAIN{main}")
        if main == PX4_MAIN_AUTO:
            return f"AUTO.{PX4_AUTO_SUB.get(sub, f'SUB{sub}')}"
        return name

    def is_attitude_mode(self, custom_mode: int) -> bool:
        return (custom_mode >> 16) & 0xFF == PX4_MAIN_OFFBOARD

    def is_landing_mode(self, custom_mode: int) -> bool:
        main, sub = split_px4_custom_mode(custom_mode)
        return main == PX4_MAIN_AUTO and sub == PX4_SUB_LAND


# ArduCopter: custom_mode is the mode number (pymavlink mode_mapping_acm, as MAVProxy shows it)
ARDUCOPTER_MODES = ARDUCOPTER_MODE_NAMES
#: GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET.thrust is thrust; clear = climb-rate demand.
GUID_OPTIONS_THRUST_AS_THRUST = 1 << 3


class ArduPilotFlavor(AutopilotFlavor):
    """ArduCopter 4.x: GUIDED_NOGPS (20) via DO_SET_MODE before arming, LAND (9) to leave.

    SET_ATTITUDE_TARGET.thrust means raw thrust only with GUID_OPTIONS bit 3 set; otherwise it
    is a climb-rate demand (0.5 = hold altitude) and raw-thrust commands from our controllers
    would climb at WPNAV_SPEED_UP as soon as they exceed 0.5. So GUID_OPTIONS is read
    (PARAM_REQUEST_READ) before arming: bit 3 set -> fly; clear -> refuse, or with
    ``allow_param_write`` set the bit (PARAM_SET) and fly only once the PARAM_VALUE echo shows
    it. GUID_TIMEOUT and FS_GCS_ENABLE are read for the log (what happens if we stop).
    ARMING_CHECK is never touched.
    """

    name = "ArduPilot"
    mode_before_arm = True
    streams_by_default = False
    failsafe_note = (
        "ArduCopter levels and holds altitude after GUID_TIMEOUT without attitude targets, "
        "then its GCS failsafe (FS_GCS_ENABLE) acts if enabled"
    )
    HOVER_PARAM = "MOT_THST_HOVER"
    REQUIRED_PARAMS = ("GUID_OPTIONS",)
    OPTIONAL_PARAMS = ("GUID_TIMEOUT", "FS_GCS_ENABLE")

    def __init__(self) -> None:
        super().__init__()
        self._writes = (0, -math.inf)  # PARAM_SET attempts, last sent t
        self._write_value: int | None = None
        self._original_options: int | None = None

    # -- modes
    def attitude_mode_command(self) -> CommandSpec:
        return CommandSpec(
            mavlink.MAV_CMD_DO_SET_MODE,
            _params(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, AC_GUIDED_NOGPS),
            "DO_SET_MODE GUIDED_NOGPS",
        )

    def land_commands(self) -> list[CommandSpec]:
        return [
            CommandSpec(
                mavlink.MAV_CMD_DO_SET_MODE,
                _params(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, AC_LAND),
                "DO_SET_MODE LAND",
            ),
            CommandSpec(mavlink.MAV_CMD_NAV_LAND, _params(), "NAV_LAND"),
        ]

    def mode_name(self, custom_mode: int) -> str:
        return ARDUCOPTER_MODES.get(custom_mode, f"MODE{custom_mode}")

    def is_attitude_mode(self, custom_mode: int) -> bool:
        return custom_mode == AC_GUIDED_NOGPS

    def is_landing_mode(self, custom_mode: int) -> bool:
        return custom_mode == AC_LAND

    def arm_retryable(self, result: int | None) -> bool:
        # ArduPilot answers FAILED while pre-arm checks fail (and says why in "PreArm: ...")
        return result in (mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_FAILED)

    def is_prearm_text(self, text: str) -> bool:
        return text.startswith(("PreArm:", "Arm:"))

    # -- parameters
    def _options(self) -> int | None:
        v = self.params.values.get("GUID_OPTIONS")
        return None if v is None else round(v)

    def _why_required(self, name: str) -> str:
        return (
            "cannot tell whether SET_ATTITUDE_TARGET thrust is raw thrust or a climb rate"
            if name == "GUID_OPTIONS"
            else super()._why_required(name)
        )

    def _on_param(self, name: str, value: float, first: bool) -> None:
        if name == "GUID_OPTIONS":
            opts = round(value)
            if first:
                self._original_options = opts
                self._notes.append(
                    f"GUID_OPTIONS = {opts}: SET_ATTITUDE_TARGET thrust is "
                    + ("raw thrust" if opts & GUID_OPTIONS_THRUST_AS_THRUST else
                       "a climb-rate demand (bit 3 clear)")
                )  # fmt: skip
            elif self._write_value is not None and opts == self._write_value:
                self._notes.append(
                    f"GUID_OPTIONS set to {opts} (was {self._original_options}; PARAM_SET "
                    "echoed): thrust is raw thrust"
                )
        elif first and name == "GUID_TIMEOUT":
            self._notes.append(f"GUID_TIMEOUT = {value:g} s (no attitude target for "
                               "that long: level, climb 0)")  # fmt: skip
        elif first and name == "FS_GCS_ENABLE":
            v = round(value)
            self._notes.append(f"FS_GCS_ENABLE = {v}" + (" (GCS failsafe off)" if v == 0 else ""))
        else:
            super()._on_param(name, value, first)

    def outgoing(self, t_s: float) -> list[tuple[str, tuple]]:
        out = super().outgoing(t_s)
        opts = self._options()
        if opts is not None and not opts & GUID_OPTIONS_THRUST_AS_THRUST and self.allow_param_write:
            n, last = self._writes
            if n < self.params.attempts and t_s - last >= self.params.retry_s:
                self._write_value = opts | GUID_OPTIONS_THRUST_AS_THRUST
                if n == 0:
                    self._notes.append(
                        f"--allow-param-write: PARAM_SET GUID_OPTIONS {self._write_value} "
                        f"(was {opts}, sets bit 3: thrust as raw thrust)"
                    )
                self._writes = (n + 1, t_s)
                out.append((
                    "param_set_send",
                    (self.target_system, self.target_component, b"GUID_OPTIONS",
                     float(self._write_value), mavlink.MAV_PARAM_TYPE_INT32),
                ))  # fmt: skip
        return out

    def thrust_is_raw(self) -> bool:
        opts = self._options()
        return opts is not None and bool(opts & GUID_OPTIONS_THRUST_AS_THRUST)

    def preflight_problem(self) -> str | None:
        if self._options() is None:
            return "waiting for GUID_OPTIONS (PARAM_REQUEST_READ)"
        if not self.thrust_is_raw():
            return "waiting for the GUID_OPTIONS write to be echoed"
        return super().preflight_problem()

    def refusal(self) -> str | None:
        refused = super().refusal()
        opts = self._options()
        if refused is not None or opts is None or opts & GUID_OPTIONS_THRUST_AS_THRUST:
            return refused
        if not self.allow_param_write:
            return (
                f"ArduPilot GUID_OPTIONS = {opts}: bit 3 (8) is clear, so SET_ATTITUDE_TARGET "
                "thrust is a climb-rate demand, but our controllers output raw thrust 0..1. "
                f"Refusing to fly. Set GUID_OPTIONS = {opts | GUID_OPTIONS_THRUST_AS_THRUST} "
                "on the autopilot (e.g. MAVProxy: param set GUID_OPTIONS "
                f"{opts | GUID_OPTIONS_THRUST_AS_THRUST}), or run fly with --allow-param-write"
            )
        n, _last = self._writes
        if n >= self.params.attempts:
            return (
                f"GUID_OPTIONS is still {opts} after {n} PARAM_SET attempts to "
                f"{self._write_value}: the autopilot did not accept the write; refusing to fly"
            )
        return None


#: HEARTBEAT.autopilot -> flavour class.
FLAVORS: dict[int, type[AutopilotFlavor]] = {
    mavlink.MAV_AUTOPILOT_PX4: Px4Flavor,
    mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: ArduPilotFlavor,
}


class UnsupportedAutopilotError(RuntimeError):
    pass


def flavor_for(autopilot: int) -> AutopilotFlavor:
    """The flavour for a HEARTBEAT.autopilot value, or :class:`UnsupportedAutopilotError`."""
    cls = FLAVORS.get(autopilot)
    if cls is None:
        known = ", ".join(f"{c.name} ({k})" for k, c in FLAVORS.items())
        raise UnsupportedAutopilotError(
            f"autopilot ({autopilot}) is not supported yet; supported: {known}"
        )
    return cls()
