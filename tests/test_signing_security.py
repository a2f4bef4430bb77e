"""MAVLink 2 signing under attack (issue 17, items 1, 2 and 4), on the real processes.

``sitl vehicle`` runs as a subprocess and talks over real UDP and TCP sockets. The
attacker is this test: pymavlink's own packer builds every packet (honest, forged and replayed
alike). Nothing of the link is mocked.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time
import timeit
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

from mavpeer import REPO
from pymavlink.dialects.v20 import common as mavlink

PY = sys.executable
KEY = bytes(range(100, 132))
WRONG_KEY = bytes(range(32))
EPOCH_S = 1420070400  # MAVLink signing epoch, 2015-01-01 00:00 UTC
NEAR_2_48 = 2**48 - 10  # the largest timestamps a 48-bit field holds
HEARTBEAT, SET_ATTITUDE_TARGET, COMMAND_ACK = 0, 82, 77


# ------------------------------------------------------------------ packets and sockets
def wall_timestamp() -> int:
    """Now in signing units (10 us since 2015-01-01), as the spec defines them."""
    return int((time.time() - EPOCH_S) * 100_000)


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def key_file(tmp_path) -> Path:
    p = tmp_path / "signing.key"
    p.write_text(KEY.hex() + "\n")
    return p


def endpoint(key: bytes | None, link_id: int = 1, timestamp: int | None = None, system=255,
             component=190) -> mavlink.MAVLink:  # fmt: skip
    """A pymavlink packer that signs with ``key`` (pymavlink's own signing code)."""
    m = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    if key is not None:
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.link_id = link_id
        m.signing.timestamp = wall_timestamp() if timestamp is None else timestamp
    return m


def command(mav: mavlink.MAVLink, cmd: int) -> bytes:
    """A COMMAND_LONG for the vehicle (1, 1); an unknown id is answered UNSUPPORTED."""
    return mavlink.MAVLink_command_long_message(1, 1, cmd, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)


def msg_id(frame: bytes) -> int:
    return frame[7] | frame[8] << 8 | frame[9] << 16


def sig_timestamp(frame: bytes) -> int:
    return int.from_bytes(frame[-12:-6], "little")


def sig_stream(frame: bytes) -> tuple[int, int, int]:
    """(link id, system, component): the stream the signing spec keys timestamps by."""
    return frame[-13], frame[5], frame[6]


class Frames:
    """Splits a MAVLink 2 byte stream (or datagrams) into whole frames."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def feed(self, data: bytes) -> list[bytes]:
        self.buf += data
        out = []
        while True:
            start = self.buf.find(0xFD)
            if start < 0:
                self.buf.clear()
                return out
            del self.buf[:start]
            if len(self.buf) < 3:
                return out
            n = 12 + self.buf[1] + (13 if self.buf[2] & 1 else 0)
            if len(self.buf) < n:
                return out
            out.append(bytes(self.buf[:n]))
            del self.buf[:n]


class Gcs:
    """A ground station on one of the vehicle's links (UDP: the vehicle sends to our port; TCP:
    we connect to its tcpin port). Receives whole frames; sends raw bytes."""

    def __init__(self, tcp_port: int | None = None) -> None:
        self.frames = Frames()
        self.addr = None
        if tcp_port is None:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(("127.0.0.1", 0))
            self.port = self.sock.getsockname()[1]
            return
        deadline = time.monotonic() + 30
        while True:
            self.sock = socket.socket()
            try:
                self.sock.connect(("127.0.0.1", tcp_port))
                return
            except ConnectionRefusedError:
                self.sock.close()
                assert time.monotonic() < deadline, "vehicle tcpin port never opened"
                time.sleep(0.1)

    def receive(self, timeout_s: float) -> list[bytes]:
        out = []
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            if not select.select([self.sock], [], [], left)[0]:
                break
            if self.sock.type == socket.SOCK_DGRAM:
                data, self.addr = self.sock.recvfrom(65535)
            else:
                data = self.sock.recv(65535)
            out += self.frames.feed(data)
        return out

    def wait_heartbeat(self, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if any(msg_id(f) == HEARTBEAT for f in self.receive(0.2)):
                return
        raise AssertionError("no HEARTBEAT from the vehicle")

    def acks(self, cmd: int, timeout_s: float, first: bool = False) -> list[bytes]:
        """COMMAND_ACKs for ``cmd`` within ``timeout_s`` (``first``: return at the first)."""
        got = []
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for f in self.receive(0.05):
                if msg_id(f) == COMMAND_ACK and int.from_bytes(f[10:12], "little") == cmd:
                    got.append(f)
            if first and got:
                break
        return got

    def send(self, data: bytes) -> None:
        if self.sock.type == socket.SOCK_DGRAM:
            self.sock.sendto(data, self.addr)
        else:
            self.sock.sendall(data)

    def close(self) -> None:
        self.sock.close()


def start(cmd: list[str], out) -> subprocess.Popen:
    return subprocess.Popen(cmd, cwd=REPO, stdout=out, stderr=subprocess.STDOUT)


def vehicle_cmd(key_file: Path, *links: str, extra=()) -> list[str]:
    mav = [a for url in links for a in ("--mavlink", url)]
    return [PY, "-m", "harness.cli", "vehicle", "--signing-key", str(key_file), *mav, *extra]


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


# ------------------------------------------------------------------ 17.1 and 17.2: the vehicle
def test_packet_captured_on_one_link_is_refused_on_every_link(key_file, tmp_path):
    """17.1: one replay state per vehicle. A signed command sent on the UDP link is replayed on
    the TCP link (and the other way round): the vehicle answers the original only. Replies go
    to every link, so a second COMMAND_ACK anywhere would mean a second execution."""
    udp = Gcs()
    tcp_port = free_tcp_port()
    links = (f"udpout://127.0.0.1:{udp.port}", f"tcpin://127.0.0.1:{tcp_port}")
    with open(tmp_path / "vehicle.out", "w+") as out:
        vehicle = start(vehicle_cmd(key_file, *links), out)
        try:
            udp.wait_heartbeat()
            tcp = Gcs(tcp_port)
            tcp.wait_heartbeat()
            gcs = endpoint(KEY, link_id=1)
            for cmd, sent_on, replayed_on in ((31010, udp, tcp), (31011, tcp, udp)):
                packet = command(gcs, cmd)
                sent_on.send(packet)
                assert len(sent_on.acks(cmd, 10.0, first=True)) == 1
                assert len(replayed_on.acks(cmd, 2.0, first=True)) == 1  # its copy of the reply
                replayed_on.send(packet)  # the capture, on the other link
                sent_on.send(packet)  # and on its own
                assert not udp.acks(cmd, 2.0) and not tcp.acks(cmd, 0.5), "replay accepted"
            tcp.close()
        finally:
            stop(vehicle)
            udp.close()


def test_wrong_key_with_a_huge_timestamp_does_not_lock_out_the_key(key_file, tmp_path):
    """17.2: the signature is checked before any timestamp is stored. Forged packets (wrong key,
    timestamp 2^48 - 10) on the honest GCS's stream and on a stream not seen yet leave both
    streams open to the key, and do not move the vehicle's own signing clock."""
    udp = Gcs()
    with open(tmp_path / "vehicle.out", "w+") as out:
        vehicle = start(vehicle_cmd(key_file, f"udpout://127.0.0.1:{udp.port}"), out)
        try:
            udp.wait_heartbeat()
            gcs = endpoint(KEY, link_id=1)
            udp.send(command(gcs, 31020))
            assert udp.acks(31020, 10.0, first=True)
            for link_id in (1, 2):
                udp.send(command(endpoint(WRONG_KEY, link_id, NEAR_2_48), 31021))
            assert not udp.acks(31021, 1.5), "forged command accepted"
            udp.send(command(gcs, 31022))  # the honest stream, after the forgery
            assert udp.acks(31022, 10.0, first=True), "the key is locked out of its stream"
            udp.send(command(endpoint(KEY, link_id=2), 31023))
            assert udp.acks(31023, 10.0, first=True), "the key is locked out of a new stream"
            frames = udp.receive(0.5)
            assert frames
            wall = time.time()
            for f in frames:
                assert abs(EPOCH_S + sig_timestamp(f) / 1e5 - wall) < 5.0
        finally:
            stop(vehicle)
            udp.close()


# ------------------------------------------------------------------ 17.4: the rule and its cost
def test_timestamp_is_max_of_last_plus_one_and_wall_clock():
    from controllers.link.datagram import Signing

    now = [1000]
    s = Signing(KEY, clock=lambda: now[0])
    assert [s.next_timestamp() for _ in range(3)] == [1000, 1001, 1002]  # a burst: +1
    now[0] = 500  # the wall clock stepped back: still monotonic
    assert s.next_timestamp() == 1003
    now[0] = 9000  # time passed: the wall clock again
    assert s.next_timestamp() == 9000
    # pymavlink's own signing (sign_packet reads .timestamp, then adds 1) follows the same rule
    mav = s.install(mavlink.MAVLink(None, 255, 190))
    frames = [mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav) for _ in range(2)]
    assert [sig_timestamp(f) for f in frames] == [9001, 9002]
    assert abs(Signing(KEY).next_timestamp() - wall_timestamp()) < 100_000  # < 1 s


def test_signing_cost_per_packet_is_microseconds():
    """The lockstep hot path signs every frame: the timestamp costs a clock read, and a signed
    frame (timestamp + SHA-256) stays in the microseconds (best of 5, a loaded machine)."""
    from controllers.link.datagram import Signing
    from harness.mavlink.wire import Framer, message_type

    s = Signing(KEY)
    n = 20_000
    stamp_us = min(timeit.repeat(s.next_timestamp, number=n, repeat=5)) / n * 1e6
    lpn = message_type(32)
    signed, plain = Framer(1, 1, Signing(KEY)), Framer(1, 1)
    values = (1234, 1.0, 2.0, -3.0, 0.1, 0.2, 0.0)
    sign_us = min(timeit.repeat(lambda: signed.pack(lpn, *values), number=n, repeat=5)) / n * 1e6
    base_us = min(timeit.repeat(lambda: plain.pack(lpn, *values), number=n, repeat=5)) / n * 1e6
    print(f"timestamp {stamp_us:.2f} us, signed frame {sign_us:.2f} us, unsigned {base_us:.2f} us")
    assert stamp_us < 5.0 and sign_us - base_us < 20.0
