"""Hover at 2 m for 10 s with MAVSDK's attitude offboard API, then land (README, "The simulated
vehicle"). The vehicle takes attitude + thrust setpoints, so the height loop is ours: thrust is
the vehicle's hover thrust (MPC_THR_HOVER) plus a PD term on the height.

    sitl vehicle &            # or PX4 SITL: it sends to udp 14540 the same way
    python examples/mavsdk_hover.py
"""

import asyncio

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.offboard import Attitude

TARGET_M, HOLD_S = 2.0, 10.0


async def main():
    mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mav.add_any_connection("udpin://0.0.0.0:14540")
    system = await mav.first_autopilot(timeout_s=10)
    action, offboard = ActionAsync(system), OffboardAsync(system)
    telemetry, param = TelemetryAsync(system), ParamAsync(system)
    hover = await param.get_param_float("MPC_THR_HOVER")
    while not (await telemetry.health()).is_armable:
        await asyncio.sleep(0.2)
    await action.arm()
    await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.0))  # roll, pitch, yaw [deg], thrust
    await offboard.start()
    top = 0.0
    loop = asyncio.get_running_loop()
    start = loop.time()
    while loop.time() - start < HOLD_S + 5.0:  # 5 s to climb, then hold
        alt = (await telemetry.position()).relative_altitude_m
        climb = -(await telemetry.velocity_ned()).down_m_s
        top = max(top, alt)
        thrust = hover + 0.05 * (TARGET_M - alt) - 0.06 * climb
        await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, min(max(thrust, 0.0), 0.9)))
        await asyncio.sleep(0.05)
    print(f"height {alt:.2f} m after {HOLD_S + 5.0:g} s (highest {top:.2f} m); landing")
    await action.land()
    while await telemetry.armed():
        await asyncio.sleep(0.2)
    print("landed and disarmed")
    mav.destroy()


if __name__ == "__main__":
    asyncio.run(main())
