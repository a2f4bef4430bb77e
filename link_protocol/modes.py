"""Autopilot mode numbers as they go on the wire (HEARTBEAT.custom_mode, DO_SET_MODE), for PX4
and ArduCopter: the one table both the simulated vehicle and ``fly`` read.

PX4 packs its mode as ``main_mode << 16 | sub_mode << 24`` (``px4_custom_mode.h``); DO_SET_MODE
carries the base mode in param1, the main mode in param2 and the AUTO sub mode in param3.
ArduCopter's ``custom_mode`` is the plain mode number (pymavlink's ``mode_mapping_acm``, as
MAVProxy shows it).
"""

from __future__ import annotations

from enum import IntEnum


class Px4MainMode(IntEnum):
    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE = 8


class Px4AutoSubMode(IntEnum):
    NONE = 0
    READY = 1
    TAKEOFF = 2
    LOITER = 3  # "HOLD"
    MISSION = 4
    RTL = 5
    LAND = 6
    FOLLOW_TARGET = 8
    PRECLAND = 9


#: main mode number -> name; AUTO sub mode number -> name
PX4_MAIN_NAMES: dict[int, str] = {int(m): m.name for m in Px4MainMode}
PX4_AUTO_SUB_NAMES: dict[int, str] = {
    int(m): m.name for m in Px4AutoSubMode if m is not Px4AutoSubMode.NONE
}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode of PX4's (main, sub) mode."""
    return (int(main) << 16) | (int(sub) << 24)


def split_px4_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(main, sub) of PX4's HEARTBEAT.custom_mode."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


#: ArduCopter Mode::Number -> name
ARDUCOPTER_MODE_NAMES: dict[int, str] = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD",
    17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB", 20: "GUIDED_NOGPS", 21: "SMART_RTL",
    22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG", 25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL",
    28: "TURTLE",
}  # fmt: skip
AC_GUIDED_NOGPS = 20
AC_LAND = 9
