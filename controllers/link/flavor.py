"""Autopilot flavours: the conventions that differ between PX4, ArduPilot, ... behind one interface.

The session (``controllers.link.session``) only talks to :class:`AutopilotFlavor`; adding an
autopilot is one new subclass registered in :data:`FLAVORS` (keyed by HEARTBEAT.autopilot).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

from .connection import mavlink

NAN = float("nan")


@dataclass(frozen=True, slots=True)
class CommandSpec:
    """One COMMAND_LONG to send: id, the seven params, and a short name for log lines."""

    command_id: int
    params: tuple[float, float, float, float, float, float, float]
    name: str


def _params(*p: float) -> tuple[float, float, float, float, float, float, float]:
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

    Stateless apart from :meth:`on_message`, which lets a flavour watch traffic (e.g. parameter
    values) for its own pre-flight checks.
    """

    name: str = "?"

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
        return CommandSpec(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, NAN, NAN, NAN, NAN, NAN, NAN), "ARM"
        )

    def disarm_command(self) -> CommandSpec:
        return CommandSpec(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, NAN, NAN, NAN, NAN, NAN, NAN), "DISARM"
        )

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

    def on_message(self, msg) -> None:  # noqa: B027 - optional hook
        """See every incoming message from the autopilot (default: nothing)."""

    def preflight_problem(self) -> str | None:
        """A reason not to fly yet with this autopilot (None = fine). Checked before arming."""
        return None

    def thrust_is_raw(self) -> bool:
        """SET_ATTITUDE_TARGET.thrust is raw collective 0..1 (not a climb-rate demand)."""
        return True


# PX4: custom_mode = main_mode << 16 | sub_mode << 24
PX4_MAIN = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
}
PX4_AUTO_SUB = {
    1: "READY",
    2: "TAKEOFF",
    3: "LOITER",
    4: "MISSION",
    5: "RTL",
    6: "LAND",
    8: "FOLLOW_TARGET",
    9: "PRECLAND",
}
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_AUTO = 4
PX4_SUB_LAND = 6


def px4_custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


class Px4Flavor(AutopilotFlavor):
    """PX4: OFFBOARD via DO_SET_MODE (1, 6), landing via NAV_LAND or AUTO.LAND."""

    name = "PX4"

    def attitude_mode_command(self) -> CommandSpec:
        return CommandSpec(
            mavlink.MAV_CMD_DO_SET_MODE,
            _params(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_OFFBOARD, 0),
            "DO_SET_MODE OFFBOARD",
        )

    def land_commands(self) -> list[CommandSpec]:
        return [
            CommandSpec(mavlink.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, NAN, NAN, NAN, NAN), "NAV_LAND"),
            CommandSpec(
                mavlink.MAV_CMD_DO_SET_MODE,
                _params(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_AUTO, PX4_SUB_LAND),
                "DO_SET_MODE AUTO.LAND",
            ),
        ]

    def mode_name(self, custom_mode: int) -> str:
        main = (custom_mode >> 16) & 0xFF
        sub = (custom_mode >> 24) & 0xFF
        name = PX4_MAIN.get(main, f"MAIN{main}")
        if main == PX4_MAIN_AUTO:
            return f"AUTO.{PX4_AUTO_SUB.get(sub, f'SUB{sub}')}"
        return name

    def is_attitude_mode(self, custom_mode: int) -> bool:
        return (custom_mode >> 16) & 0xFF == PX4_MAIN_OFFBOARD

    def is_landing_mode(self, custom_mode: int) -> bool:
        main = (custom_mode >> 16) & 0xFF
        sub = (custom_mode >> 24) & 0xFF
        return main == PX4_MAIN_AUTO and sub == PX4_SUB_LAND


#: HEARTBEAT.autopilot -> flavour class. ArduPilot (3) is added by its own issue.
FLAVORS: dict[int, type[AutopilotFlavor]] = {
    mavlink.MAV_AUTOPILOT_PX4: Px4Flavor,
}


class UnsupportedAutopilotError(RuntimeError):
    pass


def flavor_for(autopilot: int) -> AutopilotFlavor:
    """The flavour for a HEARTBEAT.autopilot value, or :class:`UnsupportedAutopilotError`."""
    cls = FLAVORS.get(autopilot)
    if cls is None:
        names = {mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: "ArduPilot"}
        known = ", ".join(f"{c.name} ({k})" for k, c in FLAVORS.items())
        raise UnsupportedAutopilotError(
            f"autopilot {names.get(autopilot, '')}({autopilot}) is not supported yet; "
            f"supported: {known}"
        )
    return cls()
