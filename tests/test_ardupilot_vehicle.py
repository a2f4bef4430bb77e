"""``sitl vehicle --flavor ardupilot`` over a real TCP socket, driven by pymavlink as a GCS would.

The vehicle runs as a subprocess (``python -m harness.cli vehicle --flavor ardupilot``) with a
tcpin link on a free port (``--no-default-link`` keeps 5760 free for parallel runs); the test is
the TCP client, like MAVProxy or ``fly --connect tcpout://...`` against ArduCopter SITL.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable
mav = mavutil.mavlink


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ApVehicle:
    """The vehicle subprocess plus a pymavlink TCP client (system 255, like a GCS)."""

    def __init__(self, *extra: str, clock: str = "realtime") -> None:
        self.port = free_tcp_port()
        self.proc = subprocess.Popen(
            [PY, "-m", "harness.cli", "vehicle", "--flavor", "ardupilot", "--no-default-link",
             "--mavlink", f"tcpin://127.0.0.1:{self.port}", "--noise-free", "--clock", clock,
             *extra],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        deadline = time.monotonic() + 30
        while True:
            try:
                self.conn = mavutil.mavlink_connection(
                    f"tcp:127.0.0.1:{self.port}", source_system=255, source_component=190,
                    retries=0,
                )  # fmt: skip
                break
            except Exception:
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    raise
                time.sleep(0.2)

    def recv(self, timeout_s: float = 0.2):
        return self.conn.recv_match(blocking=True, timeout=timeout_s)

    def collect(self, duration_s: float) -> list:
        out, end = [], time.monotonic() + duration_s
        while time.monotonic() < end:
            m = self.recv(0.1)
            if m is not None and m.get_type() != "BAD_DATA":
                out.append(m)
        return out

    def wait(self, mtype: str, cond=lambda m: True, timeout_s: float = 10.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = self.recv(0.2)
            if m is not None and m.get_type() == mtype and cond(m):
                return m
        raise AssertionError(f"no {mtype} within {timeout_s} s")

    def command(self, cmd: int, *p: float) -> None:
        p = list(p) + [0.0] * (7 - len(p))
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)

    def ack(self, cmd: int, timeout_s: float = 5.0):
        return self.wait("COMMAND_ACK", lambda m: m.command == cmd, timeout_s)

    def close(self) -> None:
        self.conn.close()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture
def vehicle_factory():
    made = []

    def make(*a, **kw):
        v = ApVehicle(*a, **kw)
        made.append(v)
        return v

    yield make
    for v in made:
        v.close()


def test_heartbeat_and_nothing_streamed_until_requested(vehicle_factory):
    v = vehicle_factory()
    msgs = v.collect(2.0)
    types = {m.get_type() for m in msgs}
    assert types <= {"HEARTBEAT", "STATUSTEXT"}, types
    hb = next(m for m in msgs if m.get_type() == "HEARTBEAT")
    assert (hb.autopilot, hb.type) == (mav.MAV_AUTOPILOT_ARDUPILOTMEGA, mav.MAV_TYPE_QUADROTOR)
    assert hb.custom_mode == 0 and hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert mavutil.mode_string_v10(hb) == "STABILIZE"  # what MAVProxy shows
    # one message by SET_MESSAGE_INTERVAL ...
    v.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1e5)
    assert v.ack(mav.MAV_CMD_SET_MESSAGE_INTERVAL).result == mav.MAV_RESULT_ACCEPTED
    v.wait("LOCAL_POSITION_NED")
    assert {m.get_type() for m in v.collect(0.5)} <= {"HEARTBEAT", "STATUSTEXT",
                                                       "LOCAL_POSITION_NED"}  # fmt: skip
    # ... and stream groups by REQUEST_DATA_STREAM, as MAVProxy asks
    v.conn.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_EXTRA1, 10, 1)
    v.wait("ATTITUDE")


def test_mode_numbers_after_set_mode_and_do_set_mode(vehicle_factory):
    v = vehicle_factory()
    v.wait("HEARTBEAT")
    v.conn.mav.set_mode_send(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 20)
    ack = v.ack(11)  # ArduPilot ACKs SET_MODE with its message id as the "command"
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    hb = v.wait("HEARTBEAT", lambda m: m.custom_mode == 20)
    assert mavutil.mode_string_v10(hb) == "GUIDED_NOGPS"
    for number, name in ((4, "GUIDED"), (5, "LOITER"), (2, "ALT_HOLD"), (9, "LAND")):
        v.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
        assert v.ack(mav.MAV_CMD_DO_SET_MODE).result == mav.MAV_RESULT_ACCEPTED, name
        hb = v.wait("HEARTBEAT", lambda m, n=number: m.custom_mode == n)
        assert mavutil.mode_string_v10(hb) == name
    v.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3)  # AUTO: no
    assert v.ack(mav.MAV_CMD_DO_SET_MODE).result == mav.MAV_RESULT_FAILED


def test_prearm_failure_reported_and_params_c_cast(vehicle_factory):
    v = vehicle_factory("--param", "SIM_PREARM_S=60")
    v.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_SYS_STATUS, 2e5)
    st = v.wait("SYS_STATUS")
    prearm = mav.MAV_SYS_STATUS_PREARM_CHECK
    assert st.onboard_control_sensors_present & prearm
    assert not st.onboard_control_sensors_health & prearm
    v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    texts = []
    ack = v.wait(
        "COMMAND_ACK",
        lambda m: m.command == mav.MAV_CMD_COMPONENT_ARM_DISARM,
    )
    assert ack.result == mav.MAV_RESULT_FAILED
    texts = [m.text for m in v.collect(1.0) if m.get_type() == "STATUSTEXT"]
    assert "PreArm: EKF attitude is bad" in texts, texts
    hb = v.wait("HEARTBEAT")
    assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    # ArduPilot parameters, float (C cast) encoding
    v.conn.mav.param_request_read_send(1, 1, b"GUID_OPTIONS", -1)
    pv = v.wait("PARAM_VALUE", lambda m: m.param_id == "GUID_OPTIONS")
    assert pv.param_value == 0.0
    v.conn.mav.param_set_send(1, 1, b"GUID_OPTIONS", 8.0, mav.MAV_PARAM_TYPE_INT32)
    pv = v.wait("PARAM_VALUE", lambda m: m.param_id == "GUID_OPTIONS")
    assert pv.param_value == 8.0
    for name in ("ARMING_CHECK", "GUID_TIMEOUT", "FS_GCS_ENABLE"):
        v.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
        v.wait("PARAM_VALUE", lambda m, n=name: m.param_id == n)


def _fly_thrust_profile(v: ApVehicle, profile, t_end: float) -> list[tuple[float, float, float]]:
    """Lockstep GCS: GUIDED_NOGPS, arm, then one SET_ATTITUDE_TARGET (level, thrust from
    ``profile(t since arm)``) per LOCAL_POSITION_NED; returns (t, z, vz) samples."""
    v.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 27777)
    v.conn.mav.set_mode_send(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 20)
    t_arm = None
    armed = False
    out = []
    end = time.monotonic() + 120
    while time.monotonic() < end:
        m = v.recv(1.0)
        if m is None:
            continue
        if m.get_type() == "HEARTBEAT":
            armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        if m.get_type() != "LOCAL_POSITION_NED":
            continue
        t = m.time_boot_ms / 1000.0
        if not armed and t > 2.5 and t_arm is None:
            v.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            t_arm = t
        thrust = profile(t - t_arm) if armed and t_arm is not None else 0.0
        v.conn.mav.set_attitude_target_send(m.time_boot_ms, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, thrust)
        if armed:
            out.append((t - t_arm, m.z, m.vz))
            if t - t_arm >= t_end:
                return out
    raise AssertionError("flight did not finish")


def _at(samples, t):
    return min(samples, key=lambda s: abs(s[0] - t))


def test_guid_options_0_thrust_is_climb_rate(vehicle_factory):
    """GUID_OPTIONS = 0: 0.5 stays on the ground / holds altitude, 0.75 climbs at half of
    WPNAV_SPEED_UP (1.25 m/s)."""
    v = vehicle_factory("--lockstep-start", "free-run", clock="lockstep")

    def profile(t):
        return 0.5 if t < 3.0 or t >= 7.0 else 0.75

    s = _fly_thrust_profile(v, profile, 14.0)
    assert abs(_at(s, 2.9)[1]) < 0.05  # 0.5 on the ground: no take-off
    vz_climb = _at(s, 6.0)[2]
    assert -1.5 < vz_climb < -1.0, vz_climb
    z10, z14 = _at(s, 10.0)[1], _at(s, 14.0)[1]
    assert z10 < -2.5 and abs(z14 - z10) < 0.3 and abs(_at(s, 14.0)[2]) < 0.2, (z10, z14)


def test_guid_options_8_thrust_is_raw(vehicle_factory):
    """GUID_OPTIONS = 8: 0.5 raw thrust is below hover (0.63): stays down; 0.8 climbs hard."""
    v = vehicle_factory("--lockstep-start", "free-run", "--param", "GUID_OPTIONS=8",
                        clock="lockstep")  # fmt: skip

    def profile(t):
        return 0.5 if t < 3.0 else 0.8

    s = _fly_thrust_profile(v, profile, 5.0)
    assert abs(_at(s, 2.9)[1]) < 0.05
    z5 = _at(s, 5.0)[1]
    assert z5 < -3.0, z5  # far above what 1.25 m/s of climb-rate demand would give
    assert not math.isnan(z5)
