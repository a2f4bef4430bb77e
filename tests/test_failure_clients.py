"""Failure injection as real clients see it (issue 20, item 4), against a real ``sitl vehicle``
process: MAVSDK-Python injects a GPS failure in flight (FailurePlugin, SYS_FAILURE_EN through
ParamPlugin) and sees ``health.is_global_position_ok`` turn false, GPS info without a fix, the
position-loss landing, and health back after ``ok``; pymavlink loses its RC (rc_signal off) in
POSCTL and its GCS heartbeat with NAV_DLL_ACT set, and each failsafe returns the vehicle."""

from __future__ import annotations

import asyncio
import math
import os
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")
from mavpeer import Peer, free_udp_port, start_vehicle
from mavsdkpeer import connect, until
from pymavlink.dialects.v20 import common as mavlink

from harness.autopilot.params import MAV_PARAM_TYPE_INT32, encode_wire
from harness.scenario.metrics import mode_names, read_csv_columns

PX4_RTL = (4 << 16) | (5 << 24)
NAN = math.nan


async def _gps_failure_flight(port: int) -> dict:
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.failure import FailureAsync
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.failure import FailureType, FailureUnit
    from mavsdk.plugins.telemetry import FlightMode

    seen: dict = {}
    mav, system = await connect(port)
    try:
        tel, action, param = TelemetryAsync(system), ActionAsync(system), ParamAsync(system)

        async def global_ok():
            return (await tel.health()).is_global_position_ok

        async def armable():
            h = await tel.health()
            return h.is_armable and h.is_global_position_ok and h.is_home_position_ok

        seen["ok_before"] = await until(armable, 20)
        await param.set_param_int("SYS_FAILURE_EN", 1)
        # the failure plugin reads SYS_FAILURE_EN when it is made (as PX4's own MAVSDK tests
        # order it: the parameter first)
        failure = FailureAsync(system)
        await action.set_takeoff_altitude(3.0)
        await action.arm()
        await action.takeoff()

        async def holding():
            mode = FlightMode(await tel.flight_mode()).name
            return mode == "HOLD" and (await tel.position()).relative_altitude_m > 2.7

        seen["holding"] = await until(holding, 20)
        await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
        seen["global_lost"] = await until(lambda: _not(global_ok()), 10)
        gps = await tel.gps_info()
        seen["fix"], seen["satellites"] = gps.fix_type.name, gps.num_satellites

        async def landing():
            return FlightMode(await tel.flight_mode()).name == "LAND"

        seen["landing"] = await until(landing, 15)  # 5 s of dead reckoning, then Descend
        seen["disarmed"] = await until(lambda: _not(tel.armed()), 30)
        await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OK, 0)
        seen["global_back"] = await until(global_ok, 10)
    finally:
        mav.destroy()
    return seen


async def _not(awaitable) -> bool:
    return not await awaitable


def test_mavsdk_sees_the_gps_failure_and_the_descend_failsafe():
    pytest.importorskip("mavsdk.asyncio")
    port = free_udp_port()
    proc = start_vehicle(port, "--clock", "realtime", "--speed", "4")
    try:
        seen = asyncio.run(asyncio.wait_for(_gps_failure_flight(port), timeout=150))
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    assert seen["ok_before"] and seen["holding"], seen
    assert seen["global_lost"] is True, seen  # health.is_global_position_ok turned false
    assert (seen["fix"], seen["satellites"]) == ("NO_GPS", 0), seen
    assert seen["landing"] and seen["disarmed"], seen
    assert seen["global_back"], seen


# ---------------------------------------------------------------------------------------------
# pymavlink: RC loss and GCS data-link loss


def _set_int(peer: Peer, name: str, value: int) -> None:
    wire = encode_wire(MAV_PARAM_TYPE_INT32, value)
    peer.send(peer.mav.param_set_encode(1, 1, name.encode(), wire, MAV_PARAM_TYPE_INT32))


def test_rc_signal_loss_in_posctl_returns_in_lockstep(tmp_path):
    """Sticks (MANUAL_CONTROL) answer every LOCAL_POSITION_NED: POSCTL, arm, climb, then
    MAV_CMD_INJECT_FAILURE rc_signal off: the sticks no longer arrive (lockstep goes on), and
    after COM_RC_LOSS_T NAV_RCL_ACT 2 returns the vehicle (RTL)."""
    peer = Peer()
    truth = tmp_path / "truth.csv"
    proc = start_vehicle(peer.port, "--clock", "lockstep", "--lockstep-start", "wait",
                         "--speed", "0", "--duration", "20", "--noise-free",
                         "--truth-csv", str(truth))  # fmt: skip
    try:
        step = 0
        for msg in peer.messages(15.0):
            if msg.get_type() == "HEARTBEAT" and msg.system_status == 7:  # POWEROFF: the end
                break
            if msg.get_type() != "LOCAL_POSITION_NED":
                continue
            step += 1
            if step == 5:  # POSCTL (main mode 3) with the sticks alive
                peer.send(peer.mav.command_long_encode(1, 1, 176, 0, 1, 3, 0, 0, 0, 0, 0))
            elif step == 8:
                peer.send(peer.mav.command_long_encode(1, 1, 400, 0, 1, *[NAN] * 6))
            elif step == 10:
                _set_int(peer, "SYS_FAILURE_EN", 1)
            elif step == 36 * 8:  # 8 s: the RC transmitter dies
                peer.send(peer.mav.command_long_encode(1, 1, 420, 0, 104, 1, 0, *[NAN] * 4))
            climb = 800 if step < 36 * 3 else 500
            peer.send(peer.mav.manual_control_encode(1, 0, 0, climb, 0, 0))
    finally:
        proc.terminate()
        proc.wait(10)
        peer.close()
    data = read_csv_columns(truth)
    modes, times = mode_names(data["mode"]), data["time_s"]
    assert set(modes[(times > 1) & (times < 8.0)]) == {"POSCTL"}
    rtl = times[modes == "RTL"]
    assert rtl.size, set(modes)
    t = float(rtl[0])
    assert 8.4 < t < 8.8, t  # COM_RC_LOSS_T = 0.5 s after the failure
    assert data["alt_m"][times < 8.0].max() > 1.5  # it was flying on the sticks
    marks = [str(e) for e in data["event"] if str(e) not in ("", "nan")]
    assert any("inject:rc_signal:off" in m for m in marks)


def test_gcs_heartbeat_loss_with_nav_dll_act_returns(tmp_path):
    """A GCS (MAV_TYPE_GCS heartbeats) takes off the vehicle to HOLD, then falls silent:
    after COM_DL_LOSS_T (5 s) NAV_DLL_ACT 2 returns it; the heartbeat back: data link regained."""
    peer = Peer()
    proc = start_vehicle(peer.port, "--clock", "realtime", "--speed", "4", "--noise-free",
                         "--param", "NAV_DLL_ACT=2", "--param", "COM_DL_LOSS_T=5")  # fmt: skip
    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)  # MAV_TYPE_GCS
    texts: list[str] = []
    modes: list[tuple[float, int]] = []
    sim_s = 0.0
    try:
        peer.wait("HEARTBEAT", 15.0)
        peer.send(hb)
        peer.send(peer.mav.command_long_encode(1, 1, 400, 0, 1, *[NAN] * 6))
        peer.send(peer.mav.command_long_encode(1, 1, 22, 0, *[NAN] * 7))
        silent_from = None  # sim time the GCS went quiet
        last_hb_sim_s = 0.0  # (about) when its last heartbeat went out
        last_hb = 0.0
        deadline = time.monotonic() + 60
        for msg in peer.messages(5.0):
            mtype = msg.get_type()
            if hasattr(msg, "time_boot_ms"):
                sim_s = msg.time_boot_ms / 1000.0
            if mtype == "STATUSTEXT":
                texts.append(msg.text)
            elif mtype == "HEARTBEAT" and msg.get_srcSystem() == 1:
                modes.append((sim_s, msg.custom_mode))
            if silent_from is None and sim_s > 10.0:
                silent_from = sim_s
            returning = any(m == PX4_RTL for _, m in modes)
            quiet = silent_from is not None and not returning
            if not quiet and time.monotonic() - last_hb > 0.2:  # 0.8 s of sim time at 4x
                peer.send(hb)
                last_hb = time.monotonic()
                if silent_from is None:
                    last_hb_sim_s = sim_s
            if "Data link regained" in texts:
                break
            assert time.monotonic() < deadline, (texts, modes[-3:])
    finally:
        proc.terminate()
        proc.wait(10)
        peer.close()
    t_rtl = next(t for t, m in modes if m == PX4_RTL)
    assert 5.0 <= t_rtl - last_hb_sim_s < 6.0, (last_hb_sim_s, t_rtl)
    assert "Failsafe: data link lost, returning" in texts
    assert "Data link regained" in texts
