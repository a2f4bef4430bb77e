"""MAVSDK 4.x (native asyncio binding) flies our vehicle exactly as it would fly PX4 SITL.

The vehicle runs with its defaults (PX4 SITL instance 0: it sends to 127.0.0.1:14540), MAVSDK
listens on udpin://0.0.0.0:14540 as in MAVSDK's own examples.
"""

from __future__ import annotations

import asyncio

import pytest
from mavpeer import start_vehicle_default_links

mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")


async def _fly_with_mavsdk() -> dict:
    from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.offboard import Attitude
    from mavsdk.plugins.telemetry import FlightMode

    seen: dict = {}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    mav = Mavsdk(config)
    try:
        await mav.add_any_connection("udpin://0.0.0.0:14540")
        system = await mav.first_autopilot(timeout_s=15)
        assert system is not None, "MAVSDK found no autopilot"
        seen["autopilot"] = await system.autopilot_type()
        telemetry, action, offboard = (
            TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        )  # fmt: skip
        for _ in range(100):  # health and telemetry arrive
            health = await telemetry.health()
            if health.is_armable:
                break
            await asyncio.sleep(0.1)
        seen["armable"] = health.is_armable
        seen["in_air_before"] = await telemetry.in_air()
        await action.arm()
        await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.78))
        await offboard.start()
        # start() returns on the COMMAND_ACK; the mode reaches MAVSDK with the next HEARTBEAT
        # (the vehicle's next tick), so give telemetry a moment before reading it
        for _ in range(40):
            mode = FlightMode(await telemetry.flight_mode()).name
            if mode == "OFFBOARD":
                break
            await asyncio.sleep(0.05)
        seen["mode_after_start"] = mode
        max_alt = 0.0
        for _ in range(300):
            position = await telemetry.position()
            max_alt = max(max_alt, position.relative_altitude_m)
            if max_alt > 2.0:
                break
            await asyncio.sleep(0.05)
        seen["max_alt_m"] = max_alt
        await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.6))
        await action.land()
        for _ in range(400):
            if not await telemetry.armed():
                break
            await asyncio.sleep(0.05)
        seen["armed_at_end"] = await telemetry.armed()
        seen["autopilot_px4"] = seen["autopilot"] == Autopilot.PX4
    finally:
        mav.destroy()
    return seen


def test_mavsdk_connects_arms_offboard_climbs_and_lands():
    proc = start_vehicle_default_links("--clock", "realtime", "--speed", "2", "--noise-free")
    try:
        seen = asyncio.run(asyncio.wait_for(_fly_with_mavsdk(), timeout=120))
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    assert seen["autopilot_px4"], seen
    assert seen["armable"] and seen["in_air_before"] is False, seen
    assert seen["mode_after_start"] == "OFFBOARD", seen
    assert seen["max_alt_m"] > 2.0, seen
    assert seen["armed_at_end"] is False, seen
