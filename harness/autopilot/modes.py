"""PX4 flight modes and their MAVLink encoding.

PX4 packs its mode into HEARTBEAT.custom_mode as ``main_mode << 16 | sub_mode << 24``
(``px4_custom_mode.h``). DO_SET_MODE (176) carries base mode in param1, main mode in param2 and the
AUTO sub mode in param3.
"""

from __future__ import annotations

from enum import IntEnum

from link_protocol.modes import (
    Px4AutoSubMode,
    Px4MainMode,
    px4_custom_mode,
    split_px4_custom_mode,
)

#: PX4's main and AUTO sub modes (the wire's numbers, shared with ``fly``)
MainMode = Px4MainMode
AutoSubMode = Px4AutoSubMode
#: PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT: the sub mode of main mode POSCTL that reports an orbit
POSCTL_SUB_ORBIT = 1


class FlightMode(IntEnum):
    """The modes this vehicle flies (a subset of PX4's nav states)."""

    MANUAL = 0
    STABILIZED = 1
    ACRO = 2
    ALTCTL = 3
    POSCTL = 4
    OFFBOARD = 5
    HOLD = 6  # AUTO.LOITER
    LAND = 7  # AUTO.LAND
    TAKEOFF = 8  # AUTO.TAKEOFF
    RTL = 9  # AUTO.RTL
    ORBIT = 10  # POSCTL sub mode ORBIT (MAV_CMD_DO_ORBIT)
    GUIDED = 11  # ArduCopter GUIDED (position/velocity targets); PX4 has none


_TO_PX4: dict[FlightMode, tuple[MainMode, AutoSubMode]] = {
    FlightMode.MANUAL: (MainMode.MANUAL, AutoSubMode.NONE),
    FlightMode.STABILIZED: (MainMode.STABILIZED, AutoSubMode.NONE),
    FlightMode.ACRO: (MainMode.ACRO, AutoSubMode.NONE),
    FlightMode.ALTCTL: (MainMode.ALTCTL, AutoSubMode.NONE),
    FlightMode.POSCTL: (MainMode.POSCTL, AutoSubMode.NONE),
    FlightMode.OFFBOARD: (MainMode.OFFBOARD, AutoSubMode.NONE),
    FlightMode.HOLD: (MainMode.AUTO, AutoSubMode.LOITER),
    FlightMode.LAND: (MainMode.AUTO, AutoSubMode.LAND),
    FlightMode.TAKEOFF: (MainMode.AUTO, AutoSubMode.TAKEOFF),
    FlightMode.RTL: (MainMode.AUTO, AutoSubMode.RTL),
}
_FROM_PX4 = {v: k for k, v in _TO_PX4.items()}
#: (main, sub) reported for the modes a PX4 DO_SET_MODE cannot select
_REPORTED_PX4 = {
    **_TO_PX4,
    FlightMode.ORBIT: (MainMode.POSCTL, POSCTL_SUB_ORBIT),
    FlightMode.GUIDED: (MainMode.AUTO, AutoSubMode.LOITER),  # not a PX4 mode; never reported
}

#: Names as QGroundControl / MAVSDK show them.
MODE_NAMES: dict[FlightMode, str] = {
    FlightMode.MANUAL: "MANUAL",
    FlightMode.STABILIZED: "STABILIZED",
    FlightMode.ACRO: "ACRO",
    FlightMode.ALTCTL: "ALTCTL",
    FlightMode.POSCTL: "POSCTL",
    FlightMode.OFFBOARD: "OFFBOARD",
    FlightMode.HOLD: "AUTO.LOITER",
    FlightMode.LAND: "AUTO.LAND",
    FlightMode.TAKEOFF: "AUTO.TAKEOFF",
    FlightMode.RTL: "AUTO.RTL",
    FlightMode.ORBIT: "ORBIT",
    FlightMode.GUIDED: "GUIDED",
}

#: Modes that fly on the vehicle's own position/altitude controller.
AUTONOMOUS_MODES = frozenset(
    {
        FlightMode.HOLD,
        FlightMode.LAND,
        FlightMode.TAKEOFF,
        FlightMode.RTL,
        FlightMode.ORBIT,
        FlightMode.GUIDED,
    }
)
#: Modes driven by MANUAL_CONTROL sticks.
MANUAL_MODES = frozenset(
    {
        FlightMode.MANUAL,
        FlightMode.STABILIZED,
        FlightMode.ACRO,
        FlightMode.ALTCTL,
        FlightMode.POSCTL,
    }
)


def px4_main_sub(mode: FlightMode) -> tuple[int, int]:
    main, sub = _REPORTED_PX4[mode]
    return int(main), int(sub)


def custom_mode(mode: FlightMode) -> int:
    """HEARTBEAT.custom_mode for ``mode`` (``main << 16 | sub << 24``)."""
    main, sub = _REPORTED_PX4[mode]
    return px4_custom_mode(main, sub)


def from_px4(main_mode: int, sub_mode: int) -> FlightMode | None:
    """Map a PX4 (main, sub) pair to a mode we fly; ``None`` if unsupported.

    Sub mode is only meaningful for AUTO; it is ignored for the other main modes (as PX4 does).
    AUTO without a sub mode means MISSION in PX4, which we do not fly.
    """
    try:
        main = MainMode(main_mode)
    except ValueError:
        return None
    if main != MainMode.AUTO:
        return _FROM_PX4.get((main, AutoSubMode.NONE))
    try:
        sub = AutoSubMode(sub_mode)
    except ValueError:
        return None
    return _FROM_PX4.get((main, sub))


def from_custom_mode(value: int) -> FlightMode | None:
    return from_px4(*split_px4_custom_mode(value))
