"""The scripted flight of a scenario (issue 19): mode changes, navigation commands and streamed
position / velocity setpoints, executed by the vehicle at their sim times as if a ground
station or a companion computer on the vehicle's own MAVLink bus sent them.

Each event goes through the commander exactly as the MAVLink message would (``handle_command``
with the COMMAND_INT frame, ``handle_position_target``), so the dialect's rules and results
apply: a command's MAV_RESULT is marked on the truth log's event column (``goto:ACCEPTED``). The
positions are local NED around the take-off point (``north_m``, ``east_m``, ``alt_m`` above
home); a goto or an orbit is turned into lat/lon the way a GCS does, around the vehicle's
current estimate. On sim time and deterministic: the same scenario and seed fly the same.

The event types are registered in :mod:`harness.scenario.sections.event_types`
(``MISSION_EVENT_TYPES``); :func:`make_mission_injection` builds one for the engine.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from harness.autopilot.geo import local_to_global
from harness.autopilot.modes import MODE_NAMES, FlightMode, px4_main_sub
from harness.autopilot.position_targets import PositionTarget
from harness.events.injections import Injection
from link_protocol.modes import ARDUCOPTER_MODE_NAMES

if TYPE_CHECKING:  # pragma: no cover
    from harness.autopilot.commander import Commander
    from harness.events.engine import EventEngine

RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED",
                4: "FAILED"}  # fmt: skip
_NAN = math.nan
#: PX4 mode names a scenario may ask for (QGroundControl's / ours) -> internal mode
PX4_MODE_BY_NAME = {name: mode for mode, name in MODE_NAMES.items()} | {
    "HOLD": FlightMode.HOLD, "LOITER": FlightMode.HOLD, "LAND": FlightMode.LAND,
    "TAKEOFF": FlightMode.TAKEOFF, "RTL": FlightMode.RTL, "RETURN": FlightMode.RTL,
}  # fmt: skip
ARDUCOPTER_MODE_BY_NAME = {name: number for number, name in ARDUCOPTER_MODE_NAMES.items()}
_POSITION_MASK = 8 | 16 | 32 | 64 | 128 | 256 | 2048  # position + yaw
_VELOCITY_MASK = 1 | 2 | 4 | 64 | 128 | 256 | 1024  # velocity + yaw rate
_GLOBAL_INT, _GLOBAL_RELATIVE_ALT_INT = 5, 6


def mode_command_params(c: Commander, name: str) -> list[float] | None:
    """DO_SET_MODE params that select mode ``name`` in the vehicle's dialect, or None."""
    name = name.upper()
    if c.conventions.name == "ArduPilot":
        number = ARDUCOPTER_MODE_BY_NAME.get(name)
        return None if number is None else [1.0, float(number), 0.0, 0, 0, 0, 0]
    mode = PX4_MODE_BY_NAME.get(name)
    if mode is None or mode in (FlightMode.ORBIT, FlightMode.GUIDED):
        return None
    main, sub = px4_main_sub(mode)
    return [1.0, float(main), float(sub), 0, 0, 0, 0]  # CUSTOM_MODE_ENABLED, main, sub


class MissionStep(Injection):
    """One scripted step; ``start`` sends it, ``label`` marks the result."""

    def __init__(self, engine: EventEngine, params: dict[str, Any], rng: np.random.Generator,
                 kind: str) -> None:  # fmt: skip
        super().__init__(engine, params, rng)
        self.kind = kind

    @property
    def commander(self) -> Commander:
        assert self.engine.vehicle is not None
        return self.engine.vehicle.commander

    def _home(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        c = self.commander
        assert c.home_ned_m is not None and c.home_geo is not None
        return c.home_ned_m, c.home_geo

    def _local_to_global(self, north_m: float, east_m: float) -> tuple[float, float]:
        st = self.commander._last_state
        assert st is not None
        n, e = float(st.pos_ned_m[0]), float(st.pos_ned_m[1])
        return local_to_global(north_m, east_m, st.lat_deg, st.lon_deg, n, e, st.alt_msl_m)

    def _send(self, now_s: float, command_id: int, p: list[float], frame=None) -> None:
        result = self.commander.handle_command(now_s, command_id, p, None, frame=frame)
        self.engine._marks.append(f"{self.kind}:{RESULT_NAMES.get(int(result), result)}")

    def start(self, now_s: float) -> None:
        c, p = self.commander, self.p
        if c._last_state is None:
            self.engine._marks.append(f"{self.kind}:no estimate yet")
            return
        _, home_geo = self._home()
        ardupilot = c.conventions.name == "ArduPilot"
        if self.kind == "arm":
            self._send(now_s, 400, [1.0, 0, 0, 0, 0, 0, 0])
        elif self.kind == "disarm":
            self._send(now_s, 400, [0.0, 0, 0, 0, 0, 0, 0])
        elif self.kind == "mode":
            params = mode_command_params(c, p["name"])
            if params is None:
                self.engine._marks.append(f"mode:{p['name']} unknown to {c.conventions.name}")
                return
            self._send(now_s, 176, params)
        elif self.kind == "takeoff":
            alt = p["alt_m"]
            if ardupilot:
                self._send(now_s, 22, [0, 0, 0, 0, 0, 0, alt if alt is not None else 2.5])
            else:  # PX4: AMSL in param 7, NaN = MIS_TAKEOFF_ALT
                p7 = home_geo[2] + alt if alt is not None else _NAN
                self._send(now_s, 22, [_NAN] * 6 + [p7])
        elif self.kind == "land":
            self._send(now_s, 21, [0.0] * 7 if ardupilot else [_NAN] * 7)
        elif self.kind == "rtl":
            self._send(now_s, 20, [0.0] * 7 if ardupilot else [_NAN] * 7)
        elif self.kind == "goto":
            lat, lon = self._local_to_global(p["north_m"], p["east_m"])
            speed = p["speed_mps"] if p["speed_mps"] is not None else -1.0
            yaw = math.radians(p["yaw_deg"]) if p["yaw_deg"] is not None else _NAN
            if ardupilot:  # COMMAND_INT with a relative altitude, as MAVProxy sends it
                self._send(now_s, 192, [speed, 1, 0, 0 if yaw != yaw else yaw, lat, lon,
                                        p["alt_m"]], _GLOBAL_RELATIVE_ALT_INT)  # fmt: skip
            else:  # MAVSDK's goto_location: AMSL altitude, yaw in radians
                self._send(now_s, 192, [speed, 1, 0, yaw, lat, lon, home_geo[2] + p["alt_m"]],
                           _GLOBAL_INT)  # fmt: skip
        elif self.kind == "orbit":
            given = p["north_m"] is not None and p["east_m"] is not None
            lat, lon = self._local_to_global(p["north_m"], p["east_m"]) if given else (_NAN, _NAN)
            alt = home_geo[2] + p["alt_m"] if p["alt_m"] is not None else _NAN
            self._send(now_s, 34, [p["radius_m"], p["speed_mps"], 0, _NAN, lat, lon, alt],
                       _GLOBAL_INT)  # fmt: skip
        elif self.kind == "change_speed":
            self._send(now_s, 178, [1.0, p["speed_mps"], -1.0, 0, 0, 0, 0])


class StreamedTarget(Injection):
    """``position_setpoint`` / ``velocity_setpoint``: one target each tick while active (what a
    companion computer streams), local NED around home; refused ones are counted as usual."""

    uses_tick = True

    def __init__(self, engine: EventEngine, params: dict[str, Any], rng: np.random.Generator,
                 velocity: bool) -> None:  # fmt: skip
        super().__init__(engine, params, rng)
        self.velocity = velocity

    def tick(self, now_s: float) -> None:
        assert self.engine.vehicle is not None
        c = self.engine.vehicle.commander
        if c.home_ned_m is None:
            return
        p = self.p
        if self.velocity:
            rate = math.radians(p["yaw_rate_dps"])
            t = PositionTarget(1, _VELOCITY_MASK, 0, 0, 0, p["vn_mps"], p["ve_mps"], p["vd_mps"],
                               0, 0, 0, 0, rate)  # fmt: skip
        else:
            yaw = math.radians(p["yaw_deg"])
            hn, he, hz = c.home_ned_m
            t = PositionTarget(1, _POSITION_MASK, hn + p["north_m"], he + p["east_m"],
                               hz - p["alt_m"], 0, 0, 0, 0, 0, 0, yaw, 0)  # fmt: skip
        c.handle_position_target(now_s, t)


MISSION_KINDS = ("arm", "disarm", "mode", "takeoff", "land", "rtl", "goto", "orbit",
                 "change_speed")  # fmt: skip


def make_mission_injection(
    engine: EventEngine, kind: str, params: dict[str, Any], rng: np.random.Generator
) -> Injection | None:
    """The injection of a mission event type, None for other types."""
    if kind in MISSION_KINDS:
        return MissionStep(engine, params, rng, kind)
    if kind in ("position_setpoint", "velocity_setpoint"):
        return StreamedTarget(engine, params, rng, kind == "velocity_setpoint")
    return None
