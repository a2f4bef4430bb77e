"""URLs, links (UDP in/out, TCP in/out), signing keys and signing over UDP, framer bytes."""

from __future__ import annotations

import math
import os
import select
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from harness.mavlink.links import TcpInLink, TcpOutLink, UdpInLink, UdpOutLink
from harness.mavlink.server import VehicleServer
from harness.mavlink.urls import DEFAULT_LINK_URLS, LinkUrlError, open_link, parse_url
from harness.mavlink.wire import Framer, Signing, message_type, signing_timestamp_now
from link_protocol.signing_keys import SigningKeyError, load_signing_key, parse_signing_key

NAN = math.nan


def test_parse_urls():
    assert parse_url("udpin://0.0.0.0:14540").scheme == "udpin"
    s = parse_url("udpout://127.0.0.1:14550")
    assert (s.scheme, s.host, s.port) == ("udpout", "127.0.0.1", 14550)
    assert parse_url("udp://:14540").host == "0.0.0.0"
    assert parse_url("tcpin://0.0.0.0:5760").scheme == "tcpin"
    assert parse_url("tcpout://10.0.0.2:5760").port == 5760
    s = parse_url("serial:///dev/ttyUSB0:921600")
    assert (s.device, s.baud) == ("/dev/ttyUSB0", 921600)
    assert parse_url("serial:///dev/ttyACM0").baud == 57600
    assert parse_url("udpin:127.0.0.1:14550").scheme == "udpin"  # pymavlink spelling
    assert DEFAULT_LINK_URLS == ("udpout://127.0.0.1:14540", "udpout://127.0.0.1:14550")
    for bad in ("ftp://x:1", "udpin://host", "udpout://h:notaport", "udpout://h:70000", "x"):
        with pytest.raises(LinkUrlError):
            parse_url(bad)


def _recv(sock, timeout=1.0):
    r, _, _ = select.select([sock], [], [], timeout)
    assert r, "nothing received"
    return sock.recvfrom(65535)


def test_udpout_sends_and_answers_peers():
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    link = open_link(f"udpout://127.0.0.1:{peer.getsockname()[1]}")
    assert isinstance(link, UdpOutLink)
    link.send(b"hello")
    data, addr = _recv(peer)
    assert data == b"hello"
    peer.sendto(b"reply", addr)
    select.select([link.fileno()], [], [], 1.0)
    assert link.recv() == [b"reply"]
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.bind(("127.0.0.1", 0))
    other.sendto(b"x", addr)
    select.select([link.fileno()], [], [], 1.0)
    assert link.recv() == [b"x"]
    link.send(b"both")
    assert _recv(peer)[0] == b"both" and _recv(other)[0] == b"both"
    link.close()
    peer.close()
    other.close()


def test_udpin_answers_sender():
    link = open_link("udpin://127.0.0.1:0")
    assert isinstance(link, UdpInLink)
    port = link.local_address[1]
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.sendto(b"hi", ("127.0.0.1", port))
    select.select([link.fileno()], [], [], 1.0)
    assert link.recv() == [b"hi"]
    link.send(b"back")
    assert _recv(client)[0] == b"back"
    link.close()
    client.close()


def test_tcp_in_and_out():
    server = TcpInLink("127.0.0.1", 0)
    port = server.local_address[1]
    client = TcpOutLink("127.0.0.1", port)
    deadline = time.monotonic() + 2.0
    got: list[bytes] = []
    while time.monotonic() < deadline and not got:
        client.send(b"ping")
        time.sleep(0.01)
        got = server.recv()
    assert b"".join(got).startswith(b"ping")
    server.send(b"pong")
    deadline = time.monotonic() + 2.0
    back: list[bytes] = []
    while time.monotonic() < deadline and not back:
        time.sleep(0.01)
        back = client.recv()
    assert back == [b"pong"]
    client.close()
    server.close()


def test_signing_key_file(tmp_path):
    key = bytes(range(32))
    raw = tmp_path / "raw.key"
    raw.write_bytes(key)
    hexf = tmp_path / "hex.key"
    hexf.write_text(key.hex() + "\n")
    assert load_signing_key(raw) == key
    assert load_signing_key(hexf) == key
    with pytest.raises(SigningKeyError, match="not found"):
        load_signing_key(tmp_path / "missing")
    with pytest.raises(SigningKeyError, match="32 raw bytes"):
        parse_signing_key(b"short")
    with pytest.raises(SigningKeyError, match="hexadecimal"):
        parse_signing_key(b"z" * 64)


@pytest.mark.parametrize("key", [None, bytes(range(32))])
def test_framer_bytes_equal_pymavlink(key):
    # a frozen clock: timestamps 5000, 5001, ... as pymavlink's +1 per packet from 5000
    fr = Framer(1, 1, Signing(key, clock=lambda: 5000) if key else None)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    if key:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = 5000
    cases = [
        (
            32,
            (1234, 1.0, 2.0, -3.0, 0.1, 0.2, 0.0),
            mavlink.MAVLink_local_position_ned_message(1234, 1.0, 2.0, -3.0, 0.1, 0.2, 0.0),
        ),
        (
            0,
            (393216, 2, 12, 129, 4, 3),
            mavlink.MAVLink_heartbeat_message(2, 12, 129, 393216, 4, 3),
        ),
        (
            31,
            (5, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 0.0),
            mavlink.MAVLink_attitude_quaternion_message(5, 1, 0, 0, 0, 0.1, 0.2, 0.3, [0, 0, 0, 0]),
        ),
        (253, (4, b"hello", 0, 0), mavlink.MAVLink_statustext_message(4, b"hello", 0, 0)),
    ]
    for msg_id, values, ref in cases:
        mav.seq = fr.seq  # pymavlink advances seq only in send()
        assert fr.pack(message_type(msg_id), *values) == ref.pack(mav)


def test_signed_vehicle_accepts_signed_refuses_unsigned_and_wrong_key():
    key = os.urandom(32)
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    srv = VehicleServer([f"udpout://127.0.0.1:{gcs.getsockname()[1]}"], signing_key=key)
    port = srv.links[0].local_address[1]

    def make(k, sign, link_id=2):
        m = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        m.robust_parsing = True
        if k is not None:
            m.signing.secret_key = k
            m.signing.sign_outgoing = sign
            m.signing.link_id = link_id
            m.signing.timestamp = signing_timestamp_now()
            m.signing.allow_unsigned_callback = lambda mav, msg_id: False
        return m

    # (forged and good streams on different link ids; a forged packet on the good one's is
    # tests/test_signing_security.py's lockout case)
    good, unsigned, wrong = make(key, True, 3), make(None, False), make(os.urandom(32), True)

    def arm_cmd(m, cmd):
        return mavlink.MAVLink_command_long_message(1, 1, cmd, 0, 1, NAN, 0, 0, 0, 0, 0).pack(m)

    now = 0.0
    from harness.dynamics.fdm import QuadrotorFdm

    st = QuadrotorFdm().state()
    for m, cmd in ((unsigned, 31001), (wrong, 31002), (good, 31003)):
        gcs.sendto(arm_cmd(m, cmd), ("127.0.0.1", port))
    gcs.sendto(
        mavlink.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", 3.0, 9).pack(unsigned),
        ("127.0.0.1", port),
    )
    time.sleep(0.01)
    srv.poll(now)
    srv.commander.update(now, st, False)
    srv.publish(now, st, None)
    assert srv.stats["unsigned_rejected"] == 2
    assert srv.stats["bad_signature"] == 1
    assert srv.params["COM_OF_LOSS_T"] == 1.0
    checker = make(key, False)
    acks = []
    while select.select([gcs], [], [], 0.2)[0]:
        data, _ = gcs.recvfrom(65535)
        for msg in checker.parse_buffer(data) or []:
            assert msg.get_type() != "BAD_DATA", msg
            assert msg._signed  # everything we send is signed with the key
            if msg.get_type() == "COMMAND_ACK":
                acks.append(msg.command)
    assert acks == [31003]
    srv.close()
    gcs.close()


def test_publish_cost_per_tick_is_small():
    """Encode+send of a full default burst; a loose bound (shared CI machines), real numbers in
    the report."""
    from harness.dynamics.fdm import QuadrotorFdm

    st = QuadrotorFdm().state()
    srv = VehicleServer(["udpout://127.0.0.1:9", "udpout://127.0.0.1:9"])
    n = 2000
    t = 0.0
    t0 = time.perf_counter()
    for _ in range(n):
        srv.poll(t)
        srv.publish(t, st, None)
        t += 1 / 36
    per_tick_us = (time.perf_counter() - t0) / n * 1e6
    srv.close()
    assert np.isfinite(per_tick_us) and per_tick_us < 400
