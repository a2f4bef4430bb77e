"""MAVSDK-Python as a ground station against a real ``sitl vehicle``: connect to the first
autopilot heard on a UDP port, and poll a telemetry condition on the event loop's clock. Shared
by the MAVSDK client tests so each one flies, not re-writes, the connection."""

from __future__ import annotations

import asyncio


async def connect(port: int):
    """A ground-station ``Mavsdk`` listening on ``port`` and the first autopilot it hears
    (within 15 s); the ``Mavsdk`` is destroyed if none is heard. The caller destroys it after."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await mav.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mav.first_autopilot(timeout_s=15)
        assert system is not None, f"MAVSDK heard no autopilot on UDP port {port} within 15 s"
    except BaseException:
        mav.destroy()
        raise
    return mav, system


async def until(check, timeout_s: float, period_s: float = 0.05):
    """Poll ``check()`` (an awaitable factory) until it is truthy or ``timeout_s`` has passed;
    the last value (falsy on a timeout, for the caller to assert with context)."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout_s
    while True:
        value = await check()
        if value or loop.time() > end:
            return value
        await asyncio.sleep(period_s)
