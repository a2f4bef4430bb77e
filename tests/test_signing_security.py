"""MAVLink 2 signing under attack (issue 17, items 1-4), on the real processes.

``sitl vehicle`` and ``fly`` run as subprocesses and talk over real UDP and TCP sockets. The
attacker is this test: pymavlink's own packer builds every packet (honest, forged and replayed
alike), and for ``fly`` a relay between the two processes records the traffic and injects
packets into the vehicle's stream (on UDP from the vehicle's own address, on TCP between frames).
Nothing of the link is mocked.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
import timeit
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

from mavpeer import REPO, free_udp_port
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


# ------------------------------------------------------------------ fly behind a relay
class Attack:
    """What the relay injects into the vehicle -> fly stream: after fly's 20th setpoint, three
    rounds (40 setpoints apart) of an unsigned HEARTBEAT saying MAV_STATE_POWEROFF, the same
    HEARTBEAT signed with a wrong key and timestamp 2^48 - 10 on the vehicle's own stream, and an
    unsigned RADIO_STATUS (which the spec lets through). Packets fly must ignore: 2 a round."""

    ROUNDS = 3
    REFUSED_PER_ROUND = 2

    def __init__(self) -> None:
        self.setpoints = 0
        self.rounds = 0
        self.unsigned = endpoint(None, system=1, component=1)
        self.forger = endpoint(WRONG_KEY, link_id=0, timestamp=NEAR_2_48, system=1, component=1)

    def from_fly(self, frames: list[bytes]) -> None:
        self.setpoints += sum(msg_id(f) == SET_ATTITUDE_TARGET for f in frames)

    def inject(self) -> bytes:
        if self.rounds >= self.ROUNDS or self.setpoints < 20 + 40 * self.rounds:
            return b""
        self.rounds += 1
        hb = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 129, 0x06000000,
            mavlink.MAV_STATE_POWEROFF, 3,
        )  # fmt: skip
        radio = mavlink.MAVLink_radio_status_message(200, 190, 100, 20, 10, 0, 0)
        return hb.pack(self.unsigned) + hb.pack(self.forger) + radio.pack(self.unsigned)


class Relay(threading.Thread):
    """Forwards between ``sitl vehicle`` and ``fly`` and records every frame with its wall
    arrival time; :class:`Attack` adds its packets after a vehicle chunk. ``down_s``: the link
    carries nothing for the first seconds (both ends still send; the relay records)."""

    def __init__(self, attack: Attack | None = None, down_s: float = 0.0) -> None:
        super().__init__(daemon=True)
        self.attack = attack
        self.up_at = time.monotonic() + down_s
        self.record: list[tuple[float, str, bytes]] = []
        self.stopping = threading.Event()
        self.error: BaseException | None = None
        self._split = {"vehicle": Frames(), "fly": Frames()}

    def _pass(self, source: str, data: bytes) -> bytes:
        """Record ``data`` (from ``source``); return what goes on to the other end."""
        now = time.time()
        frames = self._split[source].feed(data)
        self.record += [(now, source, f) for f in frames]
        if time.monotonic() < self.up_at:
            return b""
        if source == "fly":
            if self.attack is not None:
                self.attack.from_fly(frames)
            return data
        extra = self.attack.inject() if self.attack is not None else b""
        return b"".join(frames) + extra  # whole frames only: injection between frames

    def run(self) -> None:
        try:
            self.serve()
        except BaseException as exc:  # surfaced by the test
            self.error = exc

    def stop(self) -> None:
        self.stopping.set()
        self.join(timeout=5)
        assert self.error is None, self.error


class UdpRelay(Relay):
    """The vehicle's udpout link sends to :attr:`port`; fly listens on ``fly_port`` (udpin)."""

    def __init__(self, fly_port: int, **kw) -> None:
        super().__init__(**kw)
        self.fly = ("127.0.0.1", fly_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]

    def serve(self) -> None:
        vehicle = None
        while not self.stopping.is_set():
            if not select.select([self.sock], [], [], 0.05)[0]:
                continue
            data, addr = self.sock.recvfrom(65535)
            source = "fly" if addr == self.fly else "vehicle"
            if source == "vehicle":
                vehicle = addr
            out = self._pass(source, data)
            to = vehicle if source == "fly" else self.fly
            if out and to is not None:
                try:  # noqa: SIM105
                    self.sock.sendto(out, to)
                except OSError:  # fly not listening yet
                    pass
        self.sock.close()


class TcpRelay(Relay):
    """fly connects (tcpout) to :attr:`port`; the relay connects to the vehicle's tcpin port."""

    def __init__(self, vehicle_port: int, **kw) -> None:
        super().__init__(**kw)
        self.vehicle_port = vehicle_port
        self.server = socket.socket()
        self.server.bind(("127.0.0.1", 0))
        self.server.listen(1)
        self.port = self.server.getsockname()[1]

    def serve(self) -> None:
        while not select.select([self.server], [], [], 0.05)[0]:
            if self.stopping.is_set():
                return
        fly, _ = self.server.accept()
        vehicle = Gcs(self.vehicle_port).sock
        ends = {fly: ("fly", vehicle), vehicle: ("vehicle", fly)}
        while not self.stopping.is_set():
            for s in select.select(list(ends), [], [], 0.05)[0]:
                data = s.recv(65535)
                if not data:
                    return
                source, other = ends[s]
                out = self._pass(source, data)
                if out:
                    other.sendall(out)
        fly.close()
        vehicle.close()
        self.server.close()


def fly_cmd(url: str, key_file: Path, duration_s: float) -> list[str]:
    return [PY, "-m", "controllers.cli", "pid", "--connect", url, "--signing-key", str(key_file),
            "--duration", str(duration_s), "--setpoint-alt", "1.0"]  # fmt: skip


def fly_behind_relay(tmp_path, key_file, transport: str, relay_kw: dict, duration_s: float):
    """A lockstep flight of ``fly`` and ``sitl vehicle`` through a relay; returns (fly's exit
    code, fly's output, the relay)."""
    veh_args = ["--clock", "lockstep", "--noise-free"]
    with open(tmp_path / "fly.out", "w+") as fly_out, open(tmp_path / "veh.out", "w") as veh_out:
        if transport == "udp":
            fly_port = free_udp_port()
            relay = UdpRelay(fly_port, **relay_kw)
            relay.start()
            fly = start(fly_cmd(f"udpin://127.0.0.1:{fly_port}", key_file, duration_s), fly_out)
            time.sleep(0.5)  # let fly bind its port, as `sitl run` does
            link = f"udpout://127.0.0.1:{relay.port}"
            vehicle = start(vehicle_cmd(key_file, link, extra=veh_args), veh_out)
        else:
            vehicle_port = free_tcp_port()
            link = f"tcpin://127.0.0.1:{vehicle_port}"
            vehicle = start(vehicle_cmd(key_file, link, extra=veh_args), veh_out)
            relay = TcpRelay(vehicle_port, **relay_kw)
            relay.start()
            fly = start(fly_cmd(f"tcpout://127.0.0.1:{relay.port}", key_file, duration_s), fly_out)
        try:
            code = fly.wait(timeout=180)
        finally:
            for p in (fly, vehicle):
                stop(p)
            relay.stop()
        fly_out.seek(0)
        return code, fly_out.read(), relay


@pytest.mark.parametrize("transport", ["udp", "tcp"])
def test_fly_ignores_unsigned_and_forged_messages_from_the_vehicle(key_file, tmp_path, transport):
    """17.3: with a key, fly acts on no unsigned or wrongly signed message (except RADIO_STATUS)
    and counts them in its 'done' line; on UDP through its datagram decoder, on TCP through
    pymavlink's parse_buffer. The forged timestamp near 2^48 does not lock the vehicle out."""
    attack = Attack()
    code, out, _ = fly_behind_relay(tmp_path, key_file, transport, {"attack": attack}, 5.0)
    assert "powering off" not in out, out
    assert attack.rounds == Attack.ROUNDS, out
    assert code == 0 and "done (ok): landed" in out, out
    refused = Attack.ROUNDS * Attack.REFUSED_PER_ROUND
    assert f"{refused} unsigned or badly signed packets ignored" in out, out


def test_signing_timestamps_follow_the_wall_clock_in_an_accelerated_run(key_file, tmp_path):
    """17.4: every signed packet of both ends, through a lockstep run that is faster than real
    time after a link that came up 5 s late, carries a timestamp within 2 s of the wall clock
    (10 us units since 2015-01-01) that grows on its stream."""
    code, out, relay = fly_behind_relay(tmp_path, key_file, "udp", {"down_s": 5.0}, 20.0)
    assert code == 0 and "done (ok): landed" in out, out
    sources = {source for _, source, _ in relay.record}
    assert sources == {"vehicle", "fly"}
    last: dict[tuple[int, int, int], int] = {}
    worst = 0.0
    for wall, source, f in relay.record:
        assert f[2] & 1, f"unsigned packet from {source}"
        ts = sig_timestamp(f)
        worst = max(worst, abs(EPOCH_S + ts / 1e5 - wall))
        stream = sig_stream(f)
        assert ts > last.get(stream, -1), f"{source} timestamp went back on {stream}"
        last[stream] = ts
    assert worst < 2.0, f"a signing timestamp {worst:.1f} s off the wall clock"
    # the flight itself (20 s of vehicle time) was faster than real time
    flying = [w for w, s, f in relay.record if s == "fly" and msg_id(f) == SET_ATTITUDE_TARGET]
    assert len(flying) > 20 * 36 and flying[-1] - flying[0] < 20.0
    assert "0 unsigned or badly signed packets ignored" in out, out  # nothing genuine refused


# ------------------------------------------------------------------ 17.4: the rule and its cost
def test_timestamp_is_max_of_last_plus_one_and_wall_clock():
    from link_protocol.datagram import Signing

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
    from harness.mavlink.wire import Framer, message_type
    from link_protocol.datagram import Signing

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


def test_signed_setpoint_framer_sends_pymavlink_bytes():
    """fly's signed SET_ATTITUDE_TARGET fast path: with the clock frozen, pymavlink's own bytes
    (same timestamps, +1 a packet from the start value, same signature)."""
    from pymavlink import mavutil

    from controllers.link.connection import SetpointFramer
    from link_protocol.datagram import Signing

    class Sink:
        def __init__(self) -> None:
            self.mav = mavutil.mavlink.MAVLink(self, srcSystem=255, srcComponent=191)
            self.sent: list[bytes] = []

        def write(self, buf) -> None:
            self.sent.append(bytes(buf))

    ref, fast = Sink(), Sink()
    ref.mav.signing.secret_key, ref.mav.signing.sign_outgoing = KEY, True
    ref.mav.signing.link_id, ref.mav.signing.timestamp = 3, 777
    Signing(KEY, link_id=3, clock=lambda: 777).install(fast.mav)
    framer = SetpointFramer(fast)
    for k in range(300):  # sequence numbers wrap
        args = (k * 28, 1, 1, 0x07, (0.99, 0.01, -0.02, 0.1), 0.0, 0.0, 0.0, 0.6 * (k % 2))
        ref.mav.set_attitude_target_send(*args)
        framer.send(*args)
    assert fast.sent == ref.sent
    assert sig_timestamp(fast.sent[-1]) == 777 + 299
