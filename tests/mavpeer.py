"""A minimal real MAVLink peer for tests: a UDP socket and pymavlink, nothing simulated.

It plays the part of a controller/ground station in front of a real ``sitl vehicle`` process.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink2

from harness.runner.launcher import free_udp_port  # the launcher's helper, for the tests too

REPO = Path(__file__).resolve().parents[1]
_ARM, _SET_MODE = 400, 176  # MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE


class Peer:
    """Binds a UDP port (like MAVSDK's udpin) and talks MAVLink 2 to whoever sends to it."""

    def __init__(self, port: int | None = None, system_id: int = 255, component_id: int = 190):
        self.port = port or free_udp_port()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", self.port))
        self.mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.vehicle_addr: tuple[str, int] | None = None

    def messages(self, timeout_s: float = 5.0) -> Iterator[mavlink2.MAVLink_message]:
        """Yield received messages until ``timeout_s`` of wall time passes without any."""
        self.sock.settimeout(timeout_s)
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except TimeoutError:
                return
            self.vehicle_addr = addr
            yield from self.mav.parse_buffer(data) or ()

    def wait(self, msg_type: str, timeout_s: float = 5.0, cond=lambda m: True):
        deadline = time.monotonic() + timeout_s
        for msg in self.messages(timeout_s):
            if msg.get_type() == msg_type and cond(msg):
                return msg
            if time.monotonic() > deadline:
                break
        raise AssertionError(f"no {msg_type} within {timeout_s} s")

    def send(self, msg) -> None:
        assert self.vehicle_addr is not None, "no packet from the vehicle yet"
        self.sock.sendto(msg.pack(self.mav), self.vehicle_addr)

    def send_raw(self, data: bytes) -> None:
        assert self.vehicle_addr is not None
        self.sock.sendto(data, self.vehicle_addr)

    def answer_climb(self, msg, step: int, target_alt_m: float) -> None:
        """The lockstep tests' controller, answering the ``step``-th LOCAL_POSITION_NED ``msg``:
        arm at step 5, OFFBOARD at step 8 (sent before the setpoint, as ``fly`` does), then a
        level SET_ATTITUDE_TARGET echoing its time_boot_ms, thrust from a P loop on the height."""
        if step == 5:
            self.send(self.mav.command_long_encode(1, 1, _ARM, 0, 1, *[math.nan] * 6))
        if step == 8:
            self.send(self.mav.command_long_encode(1, 1, _SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
        thrust = min(0.9, max(0.0, 0.63 + 0.15 * (target_alt_m + msg.z) + 0.15 * msg.vz))
        self.send(
            self.mav.set_attitude_target_encode(
                msg.time_boot_ms, 1, 1, 0x07, (1, 0, 0, 0), 0, 0, 0, thrust
            )
        )

    def close(self) -> None:
        self.sock.close()


def start_vehicle(port: int, *extra: str, stdout=subprocess.DEVNULL) -> subprocess.Popen:
    cmd = [
        sys.executable, "-m", "harness.cli", "vehicle",
        "--mavlink", f"udpout://127.0.0.1:{port}", *extra,
    ]  # fmt: skip
    return subprocess.Popen(cmd, cwd=REPO, stdout=stdout, stderr=subprocess.PIPE)


def start_vehicle_default_links(*extra: str) -> subprocess.Popen:
    """The vehicle with PX4 SITL's default links (sends to 127.0.0.1:14540 and :14550)."""
    cmd = [sys.executable, "-m", "harness.cli", "vehicle", *extra]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def stop_vehicle_counters(proc: subprocess.Popen) -> tuple[str, dict[str, int]]:
    """SIGINT a ``sitl vehicle`` started with ``stderr=PIPE``; its stderr and the MAVLink
    counters line it prints at exit (``sitl vehicle: mavlink counters: name=N ...``)."""
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = err.decode()
    assert proc.returncode == 0, text
    line = next(ln for ln in text.splitlines() if "mavlink counters:" in ln)
    counters = {}
    for kv in line.split("mavlink counters:", 1)[1].split():
        k, _, v = kv.partition("=")
        counters[k] = int(v)
    return text, counters
