"""controllers.link.connection.DatagramParser == pymavlink's parse_buffer, message for message."""

from __future__ import annotations

import os
import random

os.environ.setdefault("MAVLINK20", "1")

from controllers.link.connection import mavlink
from link_protocol.datagram import DatagramParser, LightMessage


def _mav(system: int = 1, component: int = 1):
    m = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    m.robust_parsing = True
    return m


def _frames() -> list[bytes]:
    tx = _mav()
    msgs = [
        tx.heartbeat_encode(2, 12, 157, 393216, 4, 3),
        tx.attitude_encode(1234, 0.1, -0.2, 3.0, 0.01, 0.02, -0.03),
        tx.local_position_ned_encode(1234, 1.5, -2.0, -3.25, 0.1, 0.0, -0.5),
        tx.highres_imu_encode(
            1234000, 0.1, 0.2, -9.8, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 1013.0, 0, 1.0, 25.0, 0x1FFF, 0
        ),
        tx.attitude_quaternion_encode(1234, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, [0.0] * 4),
        tx.sys_status_encode(1, 2, 3, 250, 16000, 100, 0, 0, 0, 0, 0, 0, 90, 0, 0, 0),
        tx.extended_sys_state_encode(0, 1),
        tx.distance_sensor_encode(1234, 5, 1200, 206, 0, 0, 25, 255, 0.0, 0.0, [0.0] * 4, 100),
        tx.statustext_encode(6, b"hello world", 0, 0),
        tx.command_ack_encode(400, 0, 0, 0, 255, 191),
        tx.battery_status_encode(0, 1, 1, 2500, [4000] * 10, 100, 0, -1, 90, 0, 1, [0] * 4, 0, 0),
        tx.param_value_encode(b"COM_OF_LOSS_T", 1.0, 9, 60, 3),
        tx.autopilot_version_encode(8192, 1, 2, 3, 4, [0] * 8, [1] * 8, [2] * 8, 5, 6, 7, [0] * 18),
    ]
    return [bytes(m.pack(tx)) for m in msgs]


def _same(a, b) -> None:
    assert type(a) is type(b)
    assert a.get_type() == b.get_type()
    if a.get_type() == "BAD_DATA":
        assert bytes(a.data) == bytes(b.data) and a.reason == b.reason
        return
    assert a.to_dict() == b.to_dict()
    assert bytes(a.get_msgbuf()) == bytes(b.get_msgbuf())
    assert a.get_crc() == b.get_crc() and a.get_seq() == b.get_seq()
    assert (a.get_srcSystem(), a.get_srcComponent()) == (b.get_srcSystem(), b.get_srcComponent())
    assert vars(a.get_header()) == vars(b.get_header())
    assert a._signed == b._signed and a._fieldnames == b._fieldnames


def _check(datagrams: list[bytes]) -> None:
    ref, fast = _mav(255, 191), DatagramParser(_mav(255, 191))
    for d in datagrams:
        want = ref.parse_buffer(d) or []
        got = fast.parse(d)
        assert len(got) == len(want), d
        for a, b in zip(got, want, strict=True):
            _same(a, b)
    assert fast.mav.total_packets_received == ref.total_packets_received
    assert fast.mav.total_bytes_received == ref.total_bytes_received


def test_bursts_decode_like_pymavlink():
    frames = _frames()
    _check([b"".join(frames), *frames, b"".join(frames[1:3])])


def test_bad_data_falls_back_to_pymavlink():
    frames = _frames()
    burst = b"".join(frames[:4])
    bad_crc = bytearray(burst)
    bad_crc[len(frames[0]) + 12] ^= 0xFF  # inside the second frame's payload
    truncated = burst[:-5]
    garbage = b"\x01\x02garbage" + burst
    rng = random.Random(1)
    noise = [bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80))) for _ in range(50)]
    mixed = [frames[1] + n + frames[2] for n in noise[:10]]
    _check([bytes(bad_crc), truncated, garbage, *noise, *mixed, burst])


def test_mavlink1_and_unknown_ids_go_to_pymavlink():
    tx1 = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    v1 = bytes(tx1.attitude_encode(1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(tx1, force_mavlink1=True))
    frames = _frames()
    unknown = bytearray(frames[1])
    unknown[7:10] = (0xF0, 0xFF, 0x00)  # an id no dialect defines
    _check([v1 + frames[2], bytes(unknown) + frames[2], frames[2] + v1])


def test_wanted_skips_decoding_but_checks_crc():
    frames = _frames()
    burst = b"".join(frames[:4])
    fast = DatagramParser(_mav(255, 191), wanted={32})
    got = fast.parse(burst)
    assert [m.get_type() for m in got] == ["LOCAL_POSITION_NED"] and fast.skipped == 3
    bad = bytearray(burst)
    bad[len(frames[0]) + 12] ^= 0xFF  # corrupt ATTITUDE: reported as bad data, not skipped
    got = fast.parse(bytes(bad))
    assert [m.get_type() for m in got] == ["BAD_DATA", "LOCAL_POSITION_NED", "HIGHRES_IMU"]


class _Capture:
    def __init__(self, signing_key: bytes | None = None) -> None:
        self.mav = _mav(255, 191)
        self.mav.file = self  # pymavlink's own send writes through mav.file
        self.sent: list[bytes] = []
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = 1

    def write(self, buf) -> None:
        self.sent.append(bytes(buf))


def test_setpoint_framer_sends_pymavlink_bytes():
    from controllers.link.connection import SetpointFramer

    cases = [
        (1234, 1, 1, 0x07, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0),
        (99999, 1, 1, 0x07, (0.99, 0.01, -0.02, 0.1), 0.0, 0.0, 0.0, 0.63),
        (0, 0, 0, 0, (0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0),  # all zero: 1-byte payload
    ]
    for key in (None, b"k" * 32):
        ref, fast = _Capture(key), _Capture(key)
        framer = SetpointFramer(fast)
        for _ in range(300):  # sequence numbers wrap
            for c in cases:
                ref.mav.set_attitude_target_send(*c)
                framer.send(*c)
        assert fast.sent == ref.sent
        assert (fast.mav.seq, fast.mav.total_packets_sent, fast.mav.total_bytes_sent) == (
            ref.mav.seq, ref.mav.total_packets_sent, ref.mav.total_bytes_sent
        )  # fmt: skip


def test_decoder_on_the_vehicles_dialect_matches_pymavlink():
    """The same decoder as the vehicle's endpoint uses it: on the v20 common dialect."""
    from pymavlink.dialects.v20 import common

    tx = common.MAVLink(None, srcSystem=255, srcComponent=190)
    frames = [
        bytes(tx.set_attitude_target_encode(1234, 1, 1, 7, [1.0, 0, 0, 0], 0, 0, 0, 0.6).pack(tx)),
        bytes(tx.command_long_encode(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0).pack(tx)),
        bytes(tx.param_set_encode(1, 1, b"COM_OF_LOSS_T", 2.0, 9).pack(tx)),
        bytes(tx.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(tx)),
    ]
    burst = b"".join(frames)
    bad = bytearray(burst)
    bad[len(frames[0]) + 12] ^= 0xFF
    rng = random.Random(2)
    noise = [bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60))) for _ in range(30)]
    ref = common.MAVLink(None, srcSystem=1, srcComponent=1)
    fast = common.MAVLink(None, srcSystem=1, srcComponent=1)
    ref.robust_parsing = fast.robust_parsing = True
    decoder = DatagramParser(fast)
    for d in [burst, *frames, bytes(bad), burst[:-3], *noise, frames[0] + noise[0] + frames[1]]:
        want = ref.parse_buffer(d) or []
        got = decoder.parse(d)
        assert len(got) == len(want)
        for a, b in zip(got, want, strict=True):
            _same(a, b)
        # the vehicle drops a truncated rest per datagram: start both from an empty buffer
        for m in (ref, fast):
            m.buf, m.buf_index = bytearray(), 0
            m.expected_length = common.HEADER_LEN_V1 + 2


def test_light_messages_carry_the_same_fields():
    """``light`` ids: the fields and header ids of the full message, nothing else."""
    frames = _frames()
    full = DatagramParser(_mav(255, 191))
    light_ids = {m.get_msgId() for m in full.parse(b"".join(frames))}
    fast = DatagramParser(_mav(255, 191), light=light_ids)
    for d in frames:
        (want,) = full.parse(d)
        (got,) = fast.parse(d)
        assert type(got).__mro__[1] is LightMessage
        assert got.get_type() == want.get_type() and got.get_msgId() == want.get_msgId()
        assert got.get_srcSystem() == want.get_srcSystem() == 1
        assert got.get_srcComponent() == want.get_srcComponent()
        fields = {k: getattr(want, k) for k in want.get_fieldnames()}
        assert {k: getattr(got, k) for k in fields} == fields


def test_setpoint_framer_udpin_sendto_matches_mavudp_write():
    """The udpin fast path (one client: a plain ``sendto``) puts the same datagrams on the wire
    as pymavlink's ``mavudp.write``; with no client or several it is ``mavudp.write`` itself."""
    import socket
    import time

    from controllers.link.connection import SetpointFramer, open_connection
    from harness.runner.launcher import free_udp_port

    port = free_udp_port()
    conn = open_connection(f"udpin://127.0.0.1:{port}")
    peers = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    try:
        for p in peers:
            p.bind(("127.0.0.1", 0))
            p.settimeout(2.0)
        fast = SetpointFramer(conn)
        ref = SetpointFramer(conn)
        ref._udp_server = False  # the pymavlink path: conn.write
        args = (4321, 1, 1, 7, (0.99, 0.01, -0.02, 0.1), 0.0, 0.0, 0.0, 0.63)
        fast.send(*args)  # no client yet: mavudp.write sends nothing, neither do we
        assert conn.mav.seq == 1
        for n_clients in (1, 2):
            peers[n_clients - 1].sendto(b"hello", ("127.0.0.1", port))
            deadline = time.monotonic() + 2.0
            while len(conn.clients) < n_clients and time.monotonic() < deadline:
                conn.recv()
            got = {}
            for name, framer in (("ref", ref), ("fast", fast)):
                conn.mav.seq = 42
                framer.send(*args)
                got[name] = [p.recv(512) for p in peers[:n_clients]]
            assert got["fast"] == got["ref"]
    finally:
        conn.close()
        for p in peers:
            p.close()
