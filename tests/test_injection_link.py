"""Link faults (FaultyLink) and the runtime injections over MAVLink (MAV_CMD_INJECT_FAILURE)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from mavpeer import Peer, start_vehicle
from pymavlink.dialects.v20 import common as mavlink
from sitl_cli import sitl_run

from harness.autopilot.params import MAV_PARAM_TYPE_INT32, encode_wire
from harness.events.link import FaultyLink, frame_msg_ids
from harness.mavlink.links import Link
from harness.scenario.metrics import mode_names, read_csv_columns

INJECT = 420
S_BARO = mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE


class FakeLink(Link):
    url, kind = "udpout://fake", "udpout"

    def __init__(self) -> None:
        self.incoming: list[bytes] = []
        self.sent: list[bytes] = []

    def fileno(self) -> int:
        return -1

    def recv(self) -> list[bytes]:
        out, self.incoming = self.incoming, []
        return out

    def send(self, data: bytes) -> None:
        self.sent.append(data)

    def close(self) -> None:
        pass


def _frame(msg) -> bytes:
    return msg.pack(mavlink.MAVLink(None, srcSystem=255, srcComponent=190))


SETPOINT = _frame(
    mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.6)
)
LPOS = _frame(mavlink.MAVLink_local_position_ned_message(0, 0, 0, -2, 0, 0, 0))
HEARTBEAT = _frame(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))


def _wrapped(seed: int = 0):
    clock = {"t": 0.0}
    answered: list[float] = []
    inner = FakeLink()
    link = FaultyLink(inner, lambda: clock["t"], np.random.default_rng(seed),
                      lambda: answered.append(clock["t"]))  # fmt: skip
    return link, inner, clock, answered


def test_frame_msg_ids_reads_packed_frames():
    assert frame_msg_ids(HEARTBEAT + SETPOINT + LPOS) == [0, 82, 32]
    assert frame_msg_ids(b"garbage") == []


def test_latency_holds_datagrams_in_sim_time_and_keeps_order():
    link, inner, clock, answered = _wrapped()
    assert link.recv() == []
    link.to_vehicle.latency_s, link.to_vehicle.jitter_s = 0.1, 0.05
    inner.incoming = [HEARTBEAT, SETPOINT]
    assert link.recv() == []
    assert answered == [0.0]  # the lockstep wait is told the answer came
    clock["t"] = 0.09
    assert link.recv() == []
    clock["t"] = 0.2
    assert link.recv() == [HEARTBEAT, SETPOINT]
    # after the fault: pass-through again
    link.to_vehicle.latency_s = link.to_vehicle.jitter_s = 0.0
    inner.incoming = [SETPOINT]
    assert link.recv() == [SETPOINT]


def test_loss_is_seeded_and_outage_drops_everything():
    def pattern(seed):
        link, inner, _, _ = _wrapped(seed)
        link.to_vehicle.loss = 0.3
        got = []
        for _ in range(400):
            inner.incoming = [SETPOINT]
            got.append(bool(link.recv()))
        return got

    a, b, c = pattern(1), pattern(1), pattern(2)
    assert a == b and a != c
    assert 0.6 < np.mean(a) < 0.8
    link, inner, _, answered = _wrapped()
    link.to_vehicle.outage = link.to_controller.outage = 1
    inner.incoming = [SETPOINT]
    assert link.recv() == []
    link.send(HEARTBEAT + LPOS)
    assert inner.sent == [] and len(answered) == 2  # setpoint withheld, clock burst dropped
    link.to_controller.outage = 0
    link.send(HEARTBEAT)
    assert inner.sent == [HEARTBEAT]


def _run(tmp_path: Path, text: str, name: str) -> tuple[int, Path, str]:
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    out = tmp_path / name
    proc = sitl_run(path, out, "--no-plots", timeout=300, cwd=tmp_path)
    return proc.returncode, out, proc.stderr


LINK_SCENARIO = """
[scenario]
name = "link"
seed = 7
duration_s = 20.0
[vehicle]
clock = "lockstep"
params = {{ COM_OBL_RC_ACT = 4 }}
[controller]
command = "fly pid --setpoint-alt 2.0"
[[events]]
t_s = 6.0
until_s = 12.0
type = "link_fault"
params = {{ latency_s = 0.1, jitter_s = 0.05, loss = 0.2 }}
{extra}
[[criteria]]
expr = "not crashed"
"""


def test_link_faults_are_deterministic_in_lockstep(tmp_path):
    text = LINK_SCENARIO.format(extra="")
    runs = [_run(tmp_path, text, f"r{i}") for i in range(2)]
    for rc, _, err in runs:
        assert rc == 0, err
    a, b = ((out / "truth.csv").read_bytes() for _, out, _ in runs)
    assert a == b
    truth = read_csv_columns(runs[0][1] / "truth.csv")
    assert "failsafe" not in "".join(map(str, truth["event"]))  # 100 ms + loss: still flying


def test_link_outage_triggers_the_land_failsafe(tmp_path):
    extra = '[[events]]\nt_s = 13.0\nuntil_s = 20.0\ntype = "link_outage"\nlabel = "cut"\n'
    rc, out, err = _run(tmp_path, LINK_SCENARIO.format(extra=extra), "cut")
    assert rc == 0, err
    truth = read_csv_columns(out / "truth.csv")
    t, modes = truth["time_s"], mode_names(truth["mode"])
    assert set(modes[t < 13.0]) <= {"HOLD", "OFFBOARD"}
    land = t[modes == "LAND"]
    assert land.size and 13.9 < land[0] < 14.3  # COM_OF_LOSS_T = 1 s after the cut
    assert truth["on_ground"][-1] == 1 and truth["armed"][-1] == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["passed"] and summary["failures"] == []
    assert summary["processes"]["controller"]["failed"] is False


# ---------------------------------------------------------------------------------------------
# MAV_CMD_INJECT_FAILURE and SIM_* over MAVLink, against a real vehicle process


def _ack(peer: Peer, cmd: int, p: tuple, timeout_s: float = 5.0) -> int:
    peer.send(peer.mav.command_long_encode(1, 1, cmd, 0, *p))
    return peer.wait("COMMAND_ACK", timeout_s, lambda m: m.command == cmd).result


def _baro_healthy(peer: Peer) -> bool:
    return bool(peer.wait("SYS_STATUS", 5.0).onboard_control_sensors_health & S_BARO)


def test_inject_failure_over_mavlink(tmp_path):
    peer = Peer()
    proc = start_vehicle(peer.port, "--speed", "2", "--duration", "60", "--noise-free",
                         "--truth-csv", str(tmp_path / "truth.csv"))  # fmt: skip
    try:
        peer.wait("HEARTBEAT", 15.0)
        nan = math.nan
        # gated by SYS_FAILURE_EN (default 0): denied
        assert _ack(peer, INJECT, (3, 1, 0, nan, nan, nan, nan)) == mavlink.MAV_RESULT_DENIED
        one = encode_wire(MAV_PARAM_TYPE_INT32, 1)
        peer.send(peer.mav.param_set_encode(1, 1, b"SYS_FAILURE_EN", one, MAV_PARAM_TYPE_INT32))
        peer.wait("PARAM_VALUE", 5.0, lambda m: m.param_id == "SYS_FAILURE_EN")
        assert _baro_healthy(peer)
        assert _ack(peer, INJECT, (3, 1, 0, nan, nan, nan, nan)) == mavlink.MAV_RESULT_ACCEPTED
        deadline = time.monotonic() + 10
        while _baro_healthy(peer):
            assert time.monotonic() < deadline, "baro still healthy after 'off'"
        assert _ack(peer, INJECT, (3, 0, 0, nan, nan, nan, nan)) == mavlink.MAV_RESULT_ACCEPTED
        deadline = time.monotonic() + 10
        while not _baro_healthy(peer):
            assert time.monotonic() < deadline, "baro not back after 'ok'"
        # what we do not model: unsupported (optical flow, airspeed, a slow baro, motor garbage)
        for unit, ftype in ((5, 1), (8, 1), (3, 5), (101, 3)):
            result = _ack(peer, INJECT, (unit, ftype, 0, nan, nan, nan, nan))
            assert result == mavlink.MAV_RESULT_UNSUPPORTED, (unit, ftype)
        assert _ack(peer, INJECT, (101, 1, 2, nan, nan, nan, nan)) == mavlink.MAV_RESULT_ACCEPTED
        # SIM_* wind over PARAM_SET
        peer.send(peer.mav.param_set_encode(1, 1, b"SIM_WIND_N", 4.0, 9))
        assert peer.wait("PARAM_VALUE", 5.0, lambda m: m.param_id == "SIM_WIND_N").param_value == 4
    finally:
        proc.terminate()
        proc.wait(10)
        peer.close()
    truth = read_csv_columns(tmp_path / "truth.csv")
    marks = [str(e) for e in truth["event"] if str(e) not in ("", "nan")]
    assert "inject:baro:off" in marks and "inject:baro:ok" in marks and "inject:motor2:off" in marks


def test_vehicle_rejects_a_bad_scenario_file(tmp_path):
    bad = "--scenario"
    path = tmp_path / "bad.toml"
    path.write_text('[scenario]\nname = "x"\nduration_s = 5\n[controller]\ncommand = "fly pid '
                    '--setpoint-alt 2"\n[[events]]\nt_s = 1\ntype = "wind"\n')  # fmt: skip
    argv = [sys.executable, "-m", "harness.cli", "vehicle", bad, str(path), "--duration", "1"]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "bad.toml:6: events[0].params" in proc.stderr and "speed_mps" in proc.stderr
    assert "Traceback" not in proc.stderr
