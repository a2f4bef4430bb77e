"""MAVSDK 4.x flies the vehicle's position-controlled modes as it flies PX4 SITL (issue 19,
item 3): offboard position NED (hover within 0.2 m, a waypoint within 0.5 m, offboard.stop ->
HOLD), then take-off to a set altitude, goto_location (within 0.5 m), return_to_launch (lands
within 1 m of home and disarms). Real time at 4x (MAVSDK paces itself on the wall clock); the
vehicle sends to a free port MAVSDK listens on (no clash with PX4's 14540)."""

from __future__ import annotations

import asyncio
import math

import pytest
from mavpeer import free_udp_port, start_vehicle
from mavsdkpeer import connect, until

from harness.autopilot.geo import global_to_local, local_to_global

pytest.importorskip("mavsdk.asyncio")
SPEED = "4"


async def _offboard_flight(port: int) -> dict:
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.offboard import PositionNedYaw
    from mavsdk.plugins.telemetry import FlightMode

    seen: dict = {}
    mav, system = await connect(port)
    try:
        action, offboard, tel = ActionAsync(system), OffboardAsync(system), TelemetryAsync(system)
        await until(lambda: _armable(tel), 20)
        await action.arm()
        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, 0.0, 0.0))
        await offboard.start()
        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -3.0, 0.0))
        await asyncio.sleep(10 / float(SPEED))  # 10 s of sim time
        errors = []
        for _ in range(20):
            p = await tel.position_velocity_ned()
            errors.append(math.dist((p.position.north_m, p.position.east_m,
                                     p.position.down_m), (0.0, 0.0, -3.0)))  # fmt: skip
            await asyncio.sleep(0.05)
        seen["hover_error_m"] = max(errors)
        await offboard.set_position_ned(PositionNedYaw(5.0, 5.0, -3.0, 90.0))

        async def near():
            p = (await tel.position_velocity_ned()).position
            return math.dist((p.north_m, p.east_m, p.down_m), (5.0, 5.0, -3.0)) < 0.5

        seen["arrived"] = await until(near, 15)
        seen["yaw_deg"] = (await tel.heading()).heading_deg
        await offboard.stop()  # -> HOLD, seen in the heartbeats that follow the ACK

        async def mode_is_hold() -> bool:
            return FlightMode(await tel.flight_mode()).name == "HOLD"

        await until(mode_is_hold, 3)
        seen["mode_after_stop"] = FlightMode(await tel.flight_mode()).name
        await action.land()
        seen["disarmed"] = await until(lambda: _not(tel.armed()), 30)
        seen["landed"] = await until(lambda: _landed_state(tel, "ON_GROUND"), 5)
    finally:
        mav.destroy()
    return seen


async def _armable(tel) -> bool:
    h = await tel.health()
    return h.is_armable and h.is_home_position_ok and h.is_global_position_ok


async def _not(awaitable) -> bool:
    return not await awaitable


async def _landed_state(tel, name: str) -> str | None:
    """``name`` once telemetry reports that landed state (EXTENDED_SYS_STATE comes at 1 Hz:
    the rate MAVSDK asks for)."""
    state = (await tel.landed_state()).name
    return state if state == name else None


async def _mission_flight(port: int) -> dict:
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.telemetry import FlightMode

    seen: dict = {}
    mav, system = await connect(port)
    try:
        action, tel = ActionAsync(system), TelemetryAsync(system)
        await until(lambda: _armable(tel), 20)
        home = await tel.home()
        await action.set_takeoff_altitude(3.0)
        await action.set_return_to_launch_altitude(8.0)
        await action.arm()
        await action.takeoff()

        async def hovering():
            mode = FlightMode(await tel.flight_mode()).name
            return mode == "HOLD" and abs((await tel.position()).relative_altitude_m - 3.0) < 0.2

        seen["took_off"] = await until(hovering, 20)
        seen["in_air"] = await tel.in_air()
        lat, lon = local_to_global(20.0, 10.0, home.latitude_deg, home.longitude_deg, 0, 0)
        await action.goto_location(lat, lon, home.absolute_altitude_m + 5.0, 0.0)

        async def there():
            p = await tel.position()
            n, e = global_to_local(p.latitude_deg, p.longitude_deg, lat, lon, 0, 0)
            return math.hypot(n, e) < 0.5 and abs(p.relative_altitude_m - 5.0) < 0.5

        seen["arrived"] = await until(there, 30)
        await action.return_to_launch()
        seen["rtl_mode"] = FlightMode(await tel.flight_mode()).name
        seen["disarmed"] = await until(lambda: _not(tel.armed()), 60)
        p = await tel.position()
        n, e = global_to_local(p.latitude_deg, p.longitude_deg, home.latitude_deg,
                               home.longitude_deg, 0, 0)  # fmt: skip
        seen["home_distance_m"] = math.hypot(n, e)
        seen["landed"] = await until(lambda: _landed_state(tel, "ON_GROUND"), 5)
    finally:
        mav.destroy()
    return seen


def _fly(flight) -> dict:
    port = free_udp_port()
    proc = start_vehicle(port, "--clock", "realtime", "--speed", SPEED, "--noise-free")
    try:
        return asyncio.run(asyncio.wait_for(flight(port), timeout=150))
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_mavsdk_offboard_position_ned_hover_waypoint_and_stop():
    seen = _fly(_offboard_flight)
    assert seen["hover_error_m"] <= 0.2, seen
    assert seen["arrived"] and abs(seen["yaw_deg"] - 90.0) < 5.0, seen
    assert seen["mode_after_stop"] == "HOLD", seen
    assert seen["disarmed"] and seen["landed"] == "ON_GROUND", seen


def test_mavsdk_takeoff_goto_and_return_to_launch():
    seen = _fly(_mission_flight)
    assert seen["took_off"] and seen["in_air"], seen
    assert seen["arrived"], seen
    assert seen["rtl_mode"] == "RETURN_TO_LAUNCH", seen
    assert seen["disarmed"] and seen["home_distance_m"] < 1.0, seen
    assert seen["landed"] == "ON_GROUND", seen
