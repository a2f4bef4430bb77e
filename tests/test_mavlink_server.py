"""VehicleServer over real UDP with real pymavlink on the other side, vehicle = real QuadrotorFdm.

The "GCS" is a pymavlink MAVLink object on a UDP socket bound to a free local port; the vehicle
sends to it through a ``udpout://`` link (as PX4 SITL sends to 14540/14550) and the GCS answers
to the source address, like MAVSDK and MAVProxy do.
"""

from __future__ import annotations

import math
import select
import socket
import struct
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from harness.autopilot.commander import Commander
from harness.autopilot.modes import FlightMode, custom_mode
from harness.autopilot.params import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32, ParameterTable
from harness.dynamics.fdm import QuadrotorFdm
from harness.mavlink.server import VehicleServer

NAN = math.nan
DT = 1 / 36
GCS_SYS, GCS_COMP = 255, 190
OFFBOARD_P = (1 | 128 | 32, 6, 0, 0, 0, 0, 0)


class Gcs:
    def __init__(self, key: bytes | None = None, sign: bool = False):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
        self.mav.robust_parsing = True
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = sign
            self.mav.signing.link_id = 1
            self.mav.signing.timestamp = 1000
            self.mav.signing.allow_unsigned_callback = lambda m, i: True
        self.vehicle_addr: tuple[str, int] | None = None
        self.bursts: list[list] = []  # one list of messages per received datagram

    def send(self, msg, vehicle_port: int | None = None) -> None:
        self.send_raw(msg.pack(self.mav), vehicle_port)

    def send_raw(self, data: bytes, vehicle_port: int | None = None) -> None:
        addr = ("127.0.0.1", vehicle_port) if vehicle_port else self.vehicle_addr
        assert addr is not None, "no vehicle address yet"
        self.sock.sendto(data, addr)

    def drain(self) -> list:
        out = []
        while select.select([self.sock], [], [], 0)[0]:
            data, addr = self.sock.recvfrom(65535)
            self.vehicle_addr = addr
            msgs = self.mav.parse_buffer(data) or []
            self.bursts.append(msgs)
            out.extend(msgs)
        return out

    def close(self):
        self.sock.close()


class Bench:
    """Vehicle side: FDM + commander + server, ticked by the test (lockstep by hand)."""

    def __init__(self, gcs: Gcs, signing_key: bytes | None = None, **params):
        self.fdm = QuadrotorFdm()
        self.params = ParameterTable.px4_defaults()
        for k, v in params.items():
            self.params.set(k, v)
        self.commander = Commander(self.params)
        self.server = VehicleServer(
            [f"udpout://127.0.0.1:{gcs.port}"], self.params, self.commander, signing_key
        )
        self.gcs = gcs
        self.now = 0.0
        self.port = self.server.links[0].local_address[1]
        self.received: list = []

    def tick(self, n: int = 1, on_tick=None) -> list:
        out = []
        for _ in range(n):
            st = self.fdm.state()
            self.server.poll(self.now)
            self.commander.update(self.now, st, False)
            self.server.publish(self.now, st, None)
            self.fdm.command(self.commander.inner_loop_command(self.now, st))
            self.fdm.step(10)
            got = self.gcs.drain()
            out.extend(got)
            if on_tick is not None:
                on_tick(self, got)
            self.now += DT
        self.received.extend(out)
        return out

    def command(self, cmd_id: int, params=(0, 0, 0, 0, 0, 0, 0), target=(1, 1)) -> list:
        self.gcs.send(mavlink.MAVLink_command_long_message(*target, cmd_id, 0, *params), self.port)
        return [m for m in self.tick() if m.get_type() == "COMMAND_ACK"]

    def close(self):
        self.server.close()


@pytest.fixture
def bench():
    gcs = Gcs()
    b = Bench(gcs)
    b.tick()
    yield b
    b.close()
    gcs.close()


def _of(msgs, name):
    return [m for m in msgs if m.get_type() == name]


def test_heartbeat_px4_identity_and_immediate_on_arm(bench):
    hb = _of(bench.received, "HEARTBEAT")[0]
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.type == 2 and hb.autopilot == 12 and hb.mavlink_version == 3
    assert hb.base_mode & 1 and not hb.base_mode & 128
    assert hb.custom_mode == 0x03040000 and hb.system_status == 3
    bench.tick(5)  # heartbeat is 1 Hz: none in these ticks
    acks = bench.command(400, (1, NAN, NAN, NAN, NAN, NAN, NAN))
    assert acks[0].result == 0
    hbs = _of(bench.received[-30:], "HEARTBEAT")
    assert hbs and hbs[-1].base_mode & 128 and hbs[-1].system_status == 4


def test_every_command_acked_from_1_1_to_sender(bench):
    cases = [
        (400, (1, NAN, NAN, NAN, NAN, NAN, NAN), 0),  # arm, MAVSDK style NaNs
        (400, (0, 21196, 0, 0, 0, 0, 0), 0),  # force disarm
        (400, (NAN, 0, 0, 0, 0, 0, 0), 2),  # NaN action: denied
        (31010, (0, 0, 0, 0, 0, 0, 0), 3),  # unknown: UNSUPPORTED
        (176, OFFBOARD_P, 1),  # offboard without setpoint: TEMPORARILY_REJECTED
        (176, (1, 4, 6, 0, 0, 0, 0), 0),  # AUTO.LAND
        (176, (1, 4, 4, 0, 0, 0, 0), 2),  # MISSION: not flown here
        (21, (NAN,) * 7, 0),  # NAV_LAND
        (520, (1, 0, 0, 0, 0, 0, 0), 0),  # REQUEST_AUTOPILOT_CAPABILITIES
        (246, (1, 0, 0, 0, 0, 0, 0), 3),  # reboot: unsupported
    ]
    for cmd, params, result in cases:
        acks = bench.command(cmd, params)
        assert len(acks) == 1, cmd
        a = acks[0]
        assert (a.command, a.result) == (cmd, result), cmd
        assert (a.get_srcSystem(), a.get_srcComponent()) == (1, 1)
        assert (a.target_system, a.target_component) == (GCS_SYS, GCS_COMP)
    # COMMAND_INT is acknowledged as well
    bench.gcs.send(mavlink.MAVLink_command_int_message(1, 1, 0, 31011, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    acks = _of(bench.tick(), "COMMAND_ACK")
    assert [(a.command, a.result) for a in acks] == [(31011, 3)]
    # broadcast target (0) is ours too; another system's is not
    assert bench.command(31012, target=(0, 0))[0].result == 3
    assert bench.command(31013, target=(7, 1)) == []
    assert bench.server.stats["wrong_target"] == 1


def _rate(bench, msg_name, seconds):
    start = len(bench.received)
    bench.tick(round(seconds / DT))
    msgs = _of(bench.received[start:], msg_name)
    if len(msgs) < 2:
        return 0.0 if not msgs else 1 / seconds
    span_s = (msgs[-1].time_boot_ms - msgs[0].time_boot_ms) / 1000.0
    return (len(msgs) - 1) / span_s


def test_stream_rates_on_sim_time_after_set_message_interval(bench):
    assert _rate(bench, "ATTITUDE", 3.0) == pytest.approx(36.0, rel=0.02)  # every tick
    assert bench.command(511, (30, 100_000, 0, 0, 0, 0, 0))[0].result == 0  # 10 Hz
    assert _rate(bench, "ATTITUDE", 10.0) == pytest.approx(10.0, rel=0.03)
    assert bench.command(511, (30, 2_000_000, 0, 0, 0, 0, 0))[0].result == 0  # 0.5 Hz
    assert _rate(bench, "ATTITUDE", 10.0) == pytest.approx(0.5, rel=0.05)
    assert bench.command(511, (30, -1, 0, 0, 0, 0, 0))[0].result == 0  # disabled
    start = len(bench.received)
    bench.tick(72)
    assert _of(bench.received[start:], "ATTITUDE") == []
    assert bench.command(511, (30, 0, 0, 0, 0, 0, 0))[0].result == 0  # default again
    assert _rate(bench, "ATTITUDE", 2.0) == pytest.approx(36.0, rel=0.03)
    # MAVSDK asks for EXTENDED_SYS_STATE at 1 Hz
    assert bench.command(511, (245, 1_000_000, 0, 0, 0, 0, 0))[0].result == 0
    start = len(bench.received)
    bench.tick(round(10 / DT))
    assert len(_of(bench.received[start:], "EXTENDED_SYS_STATE")) in (10, 11)
    # GET_MESSAGE_INTERVAL answers MESSAGE_INTERVAL; unknown stream denied
    bench.command(510, (245, 0, 0, 0, 0, 0, 0))
    mi = _of(bench.received[-40:], "MESSAGE_INTERVAL")[-1]
    assert (mi.message_id, mi.interval_us) == (245, 1_000_000)
    assert bench.command(511, (9999, 1000, 0, 0, 0, 0, 0))[0].result == 2


def test_request_message_one_shots(bench):
    acks = bench.command(512, (148, 0, 0, 0, 0, 0, 0))
    assert acks[0].result == 0
    bench.tick()
    av = _of(bench.received, "AUTOPILOT_VERSION")
    assert len(av) == 1
    caps = av[0].capabilities
    for bit in (8, 16, 64, 8192):  # COMMAND_INT, PARAM_ENCODE_BYTEWISE, SET_ATTITUDE_TARGET, V2
        assert caps & bit
    assert not caps & 32  # no MAVFTP
    assert av[0].flight_sw_version >> 24 == 1
    n_home = len(_of(bench.received, "HOME_POSITION"))
    assert bench.command(512, (242, 0, 0, 0, 0, 0, 0))[0].result == 0
    bench.tick()
    homes = _of(bench.received, "HOME_POSITION")
    assert len(homes) == n_home + 1
    assert homes[-1].latitude == pytest.approx(52.5134e7, abs=10)
    assert bench.command(512, (9999, 0, 0, 0, 0, 0, 0))[0].result == 2
    bench.tick(36)
    assert len(_of(bench.received, "AUTOPILOT_VERSION")) == 1  # one shot only


def test_param_protocol_list_read_set_and_errors(bench):
    n = len(bench.params)
    bench.gcs.send(mavlink.MAVLink_param_request_list_message(1, 1))
    vals = _of(bench.tick(2), "PARAM_VALUE")
    assert len(vals) == n
    assert sorted(v.param_index for v in vals) == list(range(n))
    assert all(v.param_count == n for v in vals)
    by_name = {v.param_id: v for v in vals}
    assert by_name["COM_OF_LOSS_T"].param_value == pytest.approx(1.0)
    assert by_name["COM_OF_LOSS_T"].param_type == MAV_PARAM_TYPE_REAL32
    sysid = by_name["MAV_SYS_ID"]
    assert sysid.param_type == MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", sysid.param_value))[0] == 1  # bytewise

    # read by name and by index
    bench.gcs.send(mavlink.MAVLink_param_request_read_message(1, 1, b"COM_DISARM_PRFLT", -1))
    v = _of(bench.tick(), "PARAM_VALUE")
    assert [(x.param_id, x.param_value) for x in v] == [("COM_DISARM_PRFLT", 10.0)]
    bench.gcs.send(mavlink.MAVLink_param_request_read_message(1, 1, b"", 3))
    v = _of(bench.tick(), "PARAM_VALUE")
    assert v[0].param_index == 3 and v[0].param_id == bench.params.name_at(3)

    # set float, set int (bytewise), out of range, unknown
    bench.gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", 2.5, 9))
    v = _of(bench.tick(), "PARAM_VALUE")
    assert v[0].param_id == "COM_OF_LOSS_T" and v[0].param_value == 2.5
    assert bench.params["COM_OF_LOSS_T"] == 2.5
    wire4 = struct.unpack("<f", struct.pack("<i", 4))[0]
    bench.gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"COM_OBL_RC_ACT", wire4, 6))
    bench.tick()
    assert bench.params["COM_OBL_RC_ACT"] == 4
    bench.gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", -3.0, 9))
    got = bench.tick()
    assert _of(got, "PARAM_VALUE")[0].param_value == 2.5  # old value echoed
    assert any("rejected" in t.text for t in _of(got, "STATUSTEXT"))
    bench.gcs.send(mavlink.MAVLink_param_set_message(1, 1, b"NOT_A_PARAM", 1.0, 9))
    got = bench.tick()
    assert _of(got, "PARAM_VALUE") == []
    assert any("unknown parameter" in t.text for t in _of(got, "STATUSTEXT"))


def test_mavftp_refused_with_nak(bench):
    payload = bytearray(251)
    payload[0:2] = (7).to_bytes(2, "little")
    payload[3] = 4  # OpenFileRO
    path = b"@PARAM/param.pck"
    payload[4] = len(path)
    payload[12 : 12 + len(path)] = path
    bench.gcs.send(mavlink.MAVLink_file_transfer_protocol_message(0, 1, 1, payload))
    ftp = _of(bench.tick(), "FILE_TRANSFER_PROTOCOL")
    assert len(ftp) == 1
    p = bytes(ftp[0].payload)
    assert p[3] == 129 and p[5] == 4 and p[12] == 10  # NAK, for OpenFileRO, FileNotFound
    assert int.from_bytes(p[0:2], "little") == 8
    assert (ftp[0].target_system, ftp[0].target_component) == (GCS_SYS, GCS_COMP)


def _att_target(q=(1, 0, 0, 0), thrust=0.5, type_mask=0x07, tb=0):
    return mavlink.MAVLink_set_attitude_target_message(tb, 1, 1, type_mask, q, 0, 0, 0, thrust)


def test_offboard_rejected_accepted_and_loss_failsafe(bench):
    assert bench.command(176, OFFBOARD_P)[0].result == 1
    bench.gcs.send(_att_target(thrust=0.66))
    assert bench.command(176, OFFBOARD_P)[0].result == 0
    hb = [m for m in bench.tick(40) if m.get_type() == "HEARTBEAT"]
    assert hb[-1].custom_mode == custom_mode(FlightMode.OFFBOARD) == 393216
    assert bench.command(400, (1, NAN, NAN, NAN, NAN, NAN, NAN))[0].result == 1  # signal lost
    bench.gcs.send(_att_target(thrust=0.66))
    assert bench.command(400, (1, NAN, NAN, NAN, NAN, NAN, NAN))[0].result == 0

    def stream(b, got):  # 20 Hz-ish setpoints like MAVSDK, for 2 s
        if b.now < t_stop:
            b.gcs.send(_att_target(thrust=0.66))

    t_stop = bench.now + 2.0
    bench.tick(round(2.0 / DT), on_tick=stream)
    assert bench.commander.mode is FlightMode.OFFBOARD and not bench.commander.landed
    start = len(bench.received)
    bench.tick(round(1.2 / DT))
    new = bench.received[start:]
    assert bench.commander.mode is FlightMode.HOLD and bench.commander.failsafe
    assert any("offboard lost" in t.text for t in _of(new, "STATUSTEXT"))
    hb = _of(new, "HEARTBEAT")[-1]
    assert hb.custom_mode == 0x03040000 and hb.system_status == 5
    ess = _of(new, "EXTENDED_SYS_STATE")[-1]
    assert ess.landed_state == 2  # in air


def test_offboard_loss_to_land_then_disarm():
    gcs = Gcs()
    b = Bench(gcs, COM_OBL_RC_ACT=4)
    try:
        b.tick()
        b.gcs.send(_att_target(thrust=0.66))
        b.command(400, (1, NAN, NAN, NAN, NAN, NAN, NAN))
        assert b.command(176, OFFBOARD_P)[0].result == 0
        t_stop = b.now + 1.5
        b.tick(
            round(1.5 / DT),
            on_tick=lambda bb, g: bb.now < t_stop and bb.gcs.send(_att_target(thrust=0.66)),
        )
        b.tick(round(1.2 / DT))
        assert b.commander.mode is FlightMode.LAND
        b.tick(round(20 / DT))
        hb = _of(b.received[-500:], "HEARTBEAT")[-1]
        assert not hb.base_mode & 128
        assert _of(b.received[-500:], "EXTENDED_SYS_STATE")[-1].landed_state == 1
    finally:
        b.close()
        gcs.close()


def test_auto_disarm_after_10_s_on_ground(bench):
    assert bench.command(400, (1, NAN, NAN, NAN, NAN, NAN, NAN))[0].result == 0
    t_arm = bench.now - DT  # the tick that processed the command
    disarmed_at = []

    def watch(b, got):
        for m in got:
            if m.get_type() == "HEARTBEAT" and not m.base_mode & 128 and not disarmed_at:
                disarmed_at.append(b.now)

    bench.tick(round(11 / DT), on_tick=watch)
    assert disarmed_at and 9.99 <= disarmed_at[0] - t_arm <= 10.1
    assert any("auto preflight" in t.text for t in _of(bench.received, "STATUSTEXT"))


def test_garbage_bad_crc_unknown_and_wrong_target_counted_and_survived(bench):
    st = bench.server.stats
    gcs = bench.gcs
    gcs.send_raw(bytes(range(256)) * 3)
    good = mavlink.MAVLink_command_long_message(1, 1, 31020, 0, 0, 0, 0, 0, 0, 0, 0).pack(gcs.mav)
    bad = bytearray(good)
    bad[-1] ^= 0xFF
    gcs.send_raw(bytes(bad))
    # unknown message id 0xABCDE with a plausible frame
    unknown = bytes([0xFD, 2, 0, 0, 0, GCS_SYS, GCS_COMP, 0xDE, 0xBC, 0x0A, 1, 2, 0x34, 0x12])
    gcs.send_raw(unknown)
    gcs.send_raw(b"\xfd\x09")  # truncated frame
    gcs.send_raw(b"\x00" * 1000)
    gcs.send(mavlink.MAVLink_param_set_message(3, 1, b"COM_OF_LOSS_T", 5.0, 9))
    gcs.send(mavlink.MAVLink_command_long_message(1, 42, 31021, 0, 0, 0, 0, 0, 0, 0, 0))
    bench.tick(2)
    assert st["garbage_chunks"] >= 1
    assert st["bad_crc"] >= 1
    assert st["unknown_msgid"] + st["bad_crc"] + st["malformed"] >= 2
    assert st["wrong_target"] == 2
    assert bench.params["COM_OF_LOSS_T"] == 1.0
    # still alive and answering
    acks = bench.command(31022)
    assert [(a.command, a.result) for a in acks] == [(31022, 3)]
    # a drop report goes out within report_interval_s
    bench.tick(round(10 / DT))
    assert any("dropped" in t.text for t in _of(bench.received, "STATUSTEXT"))


def test_burst_order_local_position_ned_last_same_timestamps(bench):
    bench.command(511, (24, 0, 0, 0, 0, 0, 0))
    bench.gcs.bursts.clear()
    bench.tick(72)
    assert len(bench.gcs.bursts) == 72
    saw_many = False
    for burst in bench.gcs.bursts:
        names = [m.get_type() for m in burst]
        assert names[-1] == "LOCAL_POSITION_NED"
        assert names.count("LOCAL_POSITION_NED") == 1
        tb = burst[-1].time_boot_ms
        for m in burst:
            if hasattr(m, "time_boot_ms"):
                assert m.time_boot_ms == tb, m.get_type()
            if hasattr(m, "time_usec") and m.get_type() != "SYSTEM_TIME":
                assert abs(m.time_usec - tb * 1000) <= 500, m.get_type()
        saw_many |= len(burst) >= 6
    assert saw_many


def test_ping_and_timesync_answered(bench):
    bench.gcs.send(mavlink.MAVLink_ping_message(123456, 7, 0, 0))
    bench.gcs.send(mavlink.MAVLink_timesync_message(0, 987654321))
    got = bench.tick()
    ping = _of(got, "PING")[0]
    assert (ping.time_usec, ping.seq, ping.target_system, ping.target_component) == (
        123456,
        7,
        GCS_SYS,
        GCS_COMP,
    )
    ts = _of(got, "TIMESYNC")[0]
    assert (ts.ts1 == 987654321 and ts.tc1 == int(bench.now * 1e9) - int(DT * 1e9)) or ts.tc1 > 0


def test_nan_setpoints_rejected_never_reach_fdm(bench):
    bench.gcs.send(_att_target(q=(NAN, 0, 0, 0)))
    bench.gcs.send(_att_target(thrust=NAN))
    bench.gcs.send(
        mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 128, (1, 0, 0, 0), NAN, 0, 0, 0.5)
    )
    bench.tick()
    assert bench.server.stats["setpoints_rejected"] == 3
    assert bench.server.setpoints_received() == 0
    assert bench.command(176, OFFBOARD_P)[0].result == 1


def test_wait_for_setpoint_blocks_in_select_and_matches_echo(bench):
    srv = bench.server
    st = bench.fdm.state()
    srv.publish(bench.now, st, None)
    bench.gcs.drain()
    tb = int(bench.now * 1000 + 0.5)
    t0 = time.perf_counter()
    assert not srv.wait_for_setpoint(bench.now, 0.05)
    assert 0.045 <= time.perf_counter() - t0 < 0.5
    bench.gcs.send(_att_target(tb=tb))
    assert srv.wait_for_setpoint(bench.now, 1.0)
    # in echo mode a stale time_boot_ms does not release the next tick
    bench.now += DT
    srv.publish(bench.now, st, None)
    bench.gcs.send(_att_target(tb=tb))
    assert not srv.wait_for_setpoint(bench.now, 0.02)
    bench.gcs.send(_att_target(tb=int(bench.now * 1000 + 0.5)))
    assert srv.wait_for_setpoint(bench.now, 1.0)


def test_manual_control_in_stabilized(bench):
    bench.gcs.send(mavlink.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0))
    assert bench.command(176, (1, 7, 0, 0, 0, 0, 0))[0].result == 0  # STABILIZED
    bench.gcs.send(mavlink.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0))
    assert bench.command(400, (1, 0, 0, 0, 0, 0, 0))[0].result == 0
    bench.gcs.send(mavlink.MAVLink_manual_control_message(1, 200, 0, 500, 0, 0))
    bench.tick()
    cmd = bench.commander.inner_loop_command(bench.now, bench.fdm.state())
    assert cmd.pitch_rad == pytest.approx(-0.2 * math.radians(35.0))
    assert cmd.thrust_norm == pytest.approx(bench.commander.hover_thrust_estimate)


def test_sys_status_health_and_prearm(bench):
    bench.tick(10)
    ss = _of(bench.received, "SYS_STATUS")[-1]
    for bit in (1, 2, 4, 8, 32, 0x10000000):
        assert ss.onboard_control_sensors_present & bit
    assert ss.onboard_control_sensors_health & 0x10000000  # armable
    assert ss.battery_remaining > 90


def test_dropped_input_is_reported_in_sys_status_errors_comm(bench):
    """Garbage, bad CRCs and malformed frames all count in SYS_STATUS.errors_comm."""
    bench.gcs.send_raw(bytes(range(256)) * 3)
    bench.tick(round(1.0 / DT))  # SYS_STATUS streams at a few Hz
    st = bench.server.stats
    assert st["garbage_chunks"] >= 1
    sys_status = _of(bench.received, "SYS_STATUS")[-1]
    assert sys_status.errors_comm >= st["garbage_chunks"] + st["bad_crc"] + st["malformed"] > 0
