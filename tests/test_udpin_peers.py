"""A udpin:// endpoint keeps its client while junk floods it from many source ports (issue 17, 7).

The attack: 16 UDP sockets on 127.0.0.1 send random bytes at 200 datagrams/s each. The old peer
table (8 entries, oldest out) let every new junk address push the real client out, so the
vehicle's telemetry only reached it for a moment after each of its 1 Hz heartbeats. Now a sender
of valid MAVLink is a client that junk never displaces; junk senders have a bounded table of
their own and are counted.
"""

from __future__ import annotations

import itertools
import select
import socket
import subprocess
import sys
import threading
import time

import numpy as np
from mavpeer import REPO, free_udp_port, stop_vehicle_counters
from pymavlink.dialects.v20 import common as mavlink

from harness.mavlink.links import MAX_JUNK_PEERS, MAX_PEERS, UdpInLink

JUNK_PORTS = 16
JUNK_RATE_HZ = 200  # per port
ATTACK_S = 3.0  # the old table lost the client within ms of each heartbeat; 3 s shows it


class JunkFlood:
    """``JUNK_PORTS`` sockets, each sending random datagrams to ``addr`` at ``JUNK_RATE_HZ``."""

    def __init__(self, addr: tuple[str, int], seed: int = 17) -> None:
        self.addr = addr
        self.socks = []
        for _ in range(JUNK_PORTS):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            self.socks.append(s)
        self.rng = np.random.default_rng(seed)
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        period = 1.0 / JUNK_RATE_HZ
        t = time.monotonic()
        while not self._stop.is_set():
            for s in self.socks:
                junk = self.rng.bytes(int(self.rng.integers(8, 120)))
                if junk[0] in (0xFD, 0xFE):
                    junk = b"\x00" + junk  # junk, not a MAVLink frame by a one-in-10^9 chance
                s.sendto(junk, self.addr)
                self.sent += 1
            t += period
            delay = t - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        for s in self.socks:
            s.close()


class Client:
    """A GCS on its own UDP port talking to the vehicle's udpin port: a HEARTBEAT a second."""

    def __init__(self, vehicle_port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.addr = ("127.0.0.1", vehicle_port)
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self._next_hb = 0.0

    def heartbeat_if_due(self, period_s: float = 1.0) -> None:
        now = time.monotonic()
        if now >= self._next_hb:
            self._next_hb = now + period_s
            hb = self.mav.heartbeat_encode(6, 8, 0, 0, 4)  # GCS, MAV_AUTOPILOT_INVALID
            self.sock.sendto(hb.pack(self.mav), self.addr)

    def listen(self, duration_s: float, hb_period_s: float = 1.0) -> list[float]:
        """Wall arrival times of LOCAL_POSITION_NED during ``duration_s``."""
        times = []
        end = time.monotonic() + duration_s
        while (left := end - time.monotonic()) > 0:
            self.heartbeat_if_due(hb_period_s)
            if select.select([self.sock], [], [], min(left, 0.05))[0]:
                data = self.sock.recv(65535)
                for m in self.mav.parse_buffer(data) or ():
                    if m.get_type() == "LOCAL_POSITION_NED":
                        times.append(time.monotonic())
        return times


def _max_gap(times: list[float], start: float, end: float) -> float:
    edges = [start, *times, end]
    return max(b - a for a, b in itertools.pairwise(edges))


def test_udpin_link_keeps_its_client_and_bounds_junk_peers():
    """The link alone, real sockets: a MAVLink client stays in the table through the flood."""
    link = UdpInLink("127.0.0.1", 0)
    client = Client(link.local_address[1])
    flood = JunkFlood(link.local_address)
    try:
        client.heartbeat_if_due()
        assert select.select([link.fileno()], [], [], 2.0)[0]
        link.recv()
        client_addr = client.sock.getsockname()
        assert link.peers == [client_addr]
        flood.start()
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            select.select([link.fileno()], [], [], 0.01)
            link.recv()
            assert client_addr in link.peers
            assert len(link.peers) <= MAX_PEERS + MAX_JUNK_PEERS
        flood.stop()
        link.send(b"still there")
        assert select.select([client.sock], [], [], 1.0)[0]
        assert client.sock.recv(100) == b"still there"
        c = link.counters()
        assert c["junk_datagrams"] > 0.5 * flood.sent
        assert c["junk_peers_evicted"] >= JUNK_PORTS - MAX_JUNK_PEERS
        assert c["peers_refused"] == 0 and c["peers_replaced"] == 0
    finally:
        link.close()
        client.sock.close()


def test_vehicle_udpin_client_keeps_its_link_under_a_junk_flood():
    """A real `sitl vehicle` on udpin://, a real MAVLink client, a real flood from 16 ports."""
    port = free_udp_port()
    cmd = [
        sys.executable, "-m", "harness.cli", "vehicle",
        "--mavlink", f"udpin://127.0.0.1:{port}", "--speed", "1",
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    client = Client(port)
    flood = JunkFlood(("127.0.0.1", port))
    try:
        deadline = time.monotonic() + 60.0  # start-up on a loaded machine
        while not client.listen(0.3, hb_period_s=0.2):
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no telemetry from the vehicle"
        t0 = time.monotonic()
        quiet = client.listen(2.0)
        t1 = time.monotonic()
        flood.start()
        attacked = client.listen(ATTACK_S)
        t2 = time.monotonic()
        flood.stop()
        quiet_rate = len(quiet) / (t1 - t0)
        attack_rate = len(attacked) / (t2 - t1)
        assert quiet_rate > 10.0  # 36 Hz when the machine keeps up
        assert attack_rate >= 0.7 * quiet_rate, (quiet_rate, attack_rate)
        assert _max_gap(attacked, t1, t2) < 0.5
    finally:
        _text, counters = stop_vehicle_counters(proc)
        client.sock.close()
    assert counters["link_junk_datagrams"] > 0.5 * flood.sent
    assert counters["link_junk_peers_evicted"] > 0
    assert "link_peers_refused" not in counters
