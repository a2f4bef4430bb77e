"""VehicleServer: the vehicle's MAVLink endpoint (PX4 flavour, MAVLink 2, system 1 / component 1).

Per control tick the vehicle loop calls :meth:`VehicleServer.publish` (queued replies, then the due
telemetry streams; one datagram per link for the whole burst where it fits in 1400 bytes) and, in
lockstep, :meth:`VehicleServer.wait_for_setpoint`; in free-run it calls :meth:`VehicleServer.poll`.

Input handling: one pymavlink parser (MAVLink 2, robust parsing) per link. Malformed packets, bad
CRCs, garbage bytes, unknown message ids, messages for other systems/components, our own echoes and
(with signing) unsigned or wrongly signed messages are dropped and counted in :attr:`stats`; no
input ever raises. Counts are reported in a STATUSTEXT and a log line every ``report_interval_s``
of sim time when they changed.

Replies (COMMAND_ACK, PARAM_VALUE, STATUSTEXT, PING, TIMESYNC, MESSAGE_INTERVAL, FTP NAK,
MISSION_ACK, MISSION_COUNT) are queued and go out at the start of the next burst (deterministic in
lockstep; use :meth:`flush` to send them at once outside the tick loop).

Hostile field values in well-formed packets are refused where they enter, never raised: a
command parameter that stands for an id is checked once (:func:`_integer_param`), the stream
scheduler refuses intervals MESSAGE_INTERVAL cannot report, the parameter table refuses NaN and
out-of-bounds values (the PARAM_VALUE echo carries the kept value), and the mission protocol is
answered for a vehicle that stores no mission. Every refusal is counted in :attr:`stats`
(``commands_denied``/``_unsupported``/..., by the COMMAND_ACK encoder; ``params_rejected``;
``mission_refused``).

Signing (``signing_key``, 32 bytes): everything we send is signed; like PX4 and ArduPilot, every
unsigned or badly signed incoming message is refused (counted) except RADIO_STATUS. Telemetry still
goes out to the configured peers, signed, so a GCS without the key sees the vehicle but cannot
command it (or read parameters). One :class:`~link_protocol.datagram.Signing` serves the framer
and every link's parser: one replay state for the vehicle, so a signed packet is accepted once,
whichever link it arrives on (replayed or late copies count as bad signatures).

Parameters: PX4 bytewise encoding for INT32 values (and AUTOPILOT_VERSION advertises
PARAM_ENCODE_BYTEWISE). PARAM_SET of an INT32 parameter with param_type REAL32 is read as a plain
float value (C cast), with an integer param_type bytewise. MAVFTP is refused with a NAK
(FileNotFound for open requests, UnknownCommand otherwise) and not advertised, so MAVProxy and QGC
fall back to the parameter protocol.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import select
import time
from collections import deque
from collections.abc import Iterable

from pymavlink.dialects.v20 import common as mavlink

from harness.autopilot.commander import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    AttitudeSetpoint,
    Commander,
    ManualSetpoint,
)
from harness.autopilot.params import (
    MAV_PARAM_TYPE_INT32,
    ParamError,
    ParameterTable,
    decode_wire,
)
from harness.dynamics.state import VehicleState, fast_constructor
from harness.mavlink import telemetry as tm
from harness.mavlink.links import Link
from harness.mavlink.telemetry import StreamScheduler, TelemetryEncoder
from harness.mavlink.urls import DEFAULT_LINK_URLS, open_link
from harness.mavlink.wire import Framer
from harness.sensors.readings import SensorReadings
from link_protocol.datagram import UNSIGNED_ALLOWED, DatagramParser, Signing

log = logging.getLogger(__name__)

MAX_DATAGRAM = 1400
PARAMS_PER_BURST = 100
SEV_ERROR = 3
SEV_WARNING = 4
SEV_NOTICE = 5
SEV_INFO = 6

# ids of incoming messages we handle
_HEARTBEAT = 0
_PING = 4
_SET_MODE = 11
_PARAM_REQUEST_READ = 20
_PARAM_REQUEST_LIST = 21
_PARAM_SET = 23
_MISSION_ITEM = 39
_MISSION_REQUEST = 40
_MISSION_REQUEST_LIST = 43
_MISSION_COUNT = 44
_MISSION_CLEAR_ALL = 45
_MISSION_REQUEST_INT = 51
_REQUEST_DATA_STREAM = 66
_MANUAL_CONTROL = 69
_MISSION_ITEM_INT = 73
_COMMAND_INT = 75
_COMMAND_LONG = 76
_SET_ATTITUDE_TARGET = 82
_FILE_TRANSFER_PROTOCOL = 110
_TIMESYNC = 111

_CMD_GET_MESSAGE_INTERVAL = 510
_CMD_SET_MESSAGE_INTERVAL = 511
_CMD_REQUEST_MESSAGE = 512
_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
#: the commands whose param1 is a message id
_MESSAGE_ID_COMMANDS = frozenset(
    {_CMD_GET_MESSAGE_INTERVAL, _CMD_SET_MESSAGE_INTERVAL, _CMD_REQUEST_MESSAGE}
)
_MAX_MESSAGE_ID = 0xFFFFFF  # MAVLink 2 message ids have 24 bits
_MAX_REPORTED_MESSAGE_ID = 0xFFFF  # MESSAGE_INTERVAL.message_id is a uint16

# MAV_MISSION_TYPE (mission, geofence, rally points; ALL only for clearing) and MAV_MISSION_RESULT
_MISSION_TYPES = frozenset({0, 1, 2})
_MISSION_TYPE_ALL = 255
_MISSION_ACCEPTED = 0
_MISSION_UNSUPPORTED = 3
_MISSION_NO_SPACE = 4
_MISSION_INVALID_SEQUENCE = 13
_MISSION_MESSAGES = (
    _MISSION_ITEM, _MISSION_REQUEST, _MISSION_REQUEST_LIST, _MISSION_COUNT, _MISSION_CLEAR_ALL,
    _MISSION_REQUEST_INT, _MISSION_ITEM_INT,
)  # fmt: skip

_FTP_OPEN_OPCODES = frozenset({3, 4, 6, 11})  # ListDirectory, OpenFileRO, CreateFile, OpenFileWO
_FTP_ERR_UNKNOWN_COMMAND = 7
_FTP_ERR_FILE_NOT_FOUND = 10
_INT16_MAX = 32767

#: Counters that mean "input dropped" (reported in the periodic status line).
DROP_COUNTERS = (
    "bad_crc",
    "malformed",
    "garbage_chunks",
    "unknown_msgid",
    "wrong_target",
    "unsigned_rejected",
    "bad_signature",
    "parser_errors",
)


#: AttitudeSetpoint by position (its frozen __init__ costs ~2.5x; one setpoint a tick)
_new_attitude_setpoint = fast_constructor(AttitudeSetpoint)


def _split_datagrams(frames: list[bytes]) -> list[bytes]:
    """Frames packed in order into datagrams of at most MAX_DATAGRAM bytes (a frame is never
    split; one bigger than that goes alone)."""
    datagrams = []
    cur: list[bytes] = []
    size = 0
    for f in frames:
        if size + len(f) > MAX_DATAGRAM and cur:
            datagrams.append(b"".join(cur))
            cur, size = [], 0
        cur.append(f)
        size += len(f)
    if cur:
        datagrams.append(b"".join(cur))
    return datagrams


def _allow_all(_mav, _msg_id) -> bool:
    return True  # decide after parsing, so that refusals are counted by message type


class VehicleServer:
    """MAVLink endpoint of the simulated vehicle (see the module docstring)."""

    def __init__(
        self,
        link_urls: Iterable[str | Link] = DEFAULT_LINK_URLS,
        params: ParameterTable | None = None,
        commander: Commander | None = None,
        signing_key: bytes | None = None,
        system_id: int = 1,
        component_id: int = 1,
        report_interval_s: float = 10.0,
        tap=None,
        spin_wall_s: float = 0.002,
    ) -> None:
        """``tap``: optional ``f(packet: bytes)`` called with every MAVLink packet sent and every
        valid packet received (for a .tlog). ``spin_wall_s``: wall seconds that
        :meth:`wait_for_setpoint` busy-polls before it blocks in select (0: block at once)."""
        if spin_wall_s < 0:
            raise ValueError(f"spin_wall_s must be >= 0, got {spin_wall_s}")
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError("signing_key must be 32 bytes")
        self.params = params if params is not None else ParameterTable.px4_defaults()
        self.commander = commander if commander is not None else Commander(self.params)
        self.system_id = system_id
        self.component_id = component_id
        self.signing_key = signing_key
        self.stats: dict[str, int] = {
            "rx_bytes": 0,
            "rx_packets": 0,
            "tx_packets": 0,
            "tx_bytes": 0,
            "commands": 0,
            "setpoints": 0,
            "setpoints_rejected": 0,
            "ignored": 0,
            "own_echo": 0,
            **{k: 0 for k in DROP_COUNTERS},
        }
        self.links: list[Link] = []
        try:
            for u in link_urls:
                self.links.append(u if isinstance(u, Link) else open_link(u))
        except Exception:
            self.close()
            raise
        #: the vehicle's one signing state (framer and all parsers), None without a key
        self.signing = None
        if signing_key is not None:
            self.signing = Signing(signing_key, allow_unsigned_callback=_allow_all)
        self._parsers = [DatagramParser(self._make_parser()) for _ in self.links]
        self.framer = Framer(system_id, component_id, self.signing)
        #: PX4 or ArduPilot dialect (harness.autopilot.conventions), from the commander
        self.conventions = self.commander.conventions
        self.scheduler = StreamScheduler(self.conventions.default_intervals(tm.DEFAULT_INTERVALS_S))
        self._last_burst_had_clock = False
        self.telemetry = TelemetryEncoder(self.framer, self.commander, self.stats)
        self._replies: list[bytes] = []
        self._param_queue: deque[int] = deque()
        self._now_s = 0.0
        self._last_state: VehicleState | None = None
        self._seen_change_seq = -1
        self._burst_tb_ms: int | None = None
        self._answered = False
        self._echo_mode = False
        self.report_interval_s = report_interval_s
        self._next_report_s = report_interval_s
        self._reported_drops = 0
        self.tap = tap
        #: Wall seconds that wait_for_setpoint busy-polls before it blocks in select.
        self.spin_wall_s = spin_wall_s
        self._last_burst: list[bytes] = []
        self._handlers = {
            _HEARTBEAT: self._on_heartbeat,
            _PING: self._on_ping,
            _SET_MODE: self._on_set_mode,
            _REQUEST_DATA_STREAM: self._on_request_data_stream,
            _PARAM_REQUEST_READ: self._on_param_request_read,
            _PARAM_REQUEST_LIST: self._on_param_request_list,
            _PARAM_SET: self._on_param_set,
            _MANUAL_CONTROL: self._on_manual_control,
            _COMMAND_INT: self._on_command,
            _COMMAND_LONG: self._on_command,
            _SET_ATTITUDE_TARGET: self._on_set_attitude_target,
            _FILE_TRANSFER_PROTOCOL: self._on_ftp,
            _TIMESYNC: self._on_timesync,
            **dict.fromkeys(_MISSION_MESSAGES, self._on_mission),
        }

    # ------------------------------------------------------------------ setup
    def _make_parser(self) -> mavlink.MAVLink:
        p = mavlink.MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
        p.robust_parsing = True
        if self.signing is not None:
            self.signing.install(p)  # shared: a replacement parser keeps the replay state
        return p

    # ------------------------------------------------------------------ input
    def poll(self, now_s: float) -> int:
        """Read and dispatch all pending input (never blocks). Returns setpoints accepted."""
        self._now_s = now_s
        n = 0
        for i, link in enumerate(self.links):
            datagram = link.kind in ("udpin", "udpout")
            for chunk in link.recv():
                decoder = self._parsers[i]  # _feed replaces a decoder whose parser raised
                n += self._feed(datagram, decoder, chunk)
                if datagram and decoder.drop_partial():
                    self.stats["malformed"] += 1  # the truncated rest of a frame
        return n

    def _feed(self, datagram: bool, decoder: DatagramParser, chunk: bytes) -> int:
        st = self.stats
        st["rx_bytes"] += len(chunk)
        try:
            # whole UDP datagrams: the fast decoder; streams: pymavlink's byte-wise parser
            msgs = decoder.parse(chunk) if datagram else decoder.mav.parse_buffer(chunk)
        except Exception:  # pymavlink should not raise with robust_parsing; never trust it
            st["parser_errors"] += 1
            idx = self._parsers.index(decoder)
            self._parsers[idx] = DatagramParser(self._make_parser())
            return 0
        if not msgs:
            return 0
        n = 0
        for m in msgs:
            n += self._dispatch(m)
        return n

    def _dispatch(self, m) -> int:
        st = self.stats
        msg_id = m.get_msgId()
        if msg_id < 0:  # BAD_DATA, or a good frame of an id the dialect lacks (MAVLink_unknown)
            if isinstance(m, mavlink.MAVLink_unknown):  # its id is -2 (MAVLINK_MSG_ID_UNKNOWN)
                st["unknown_msgid"] += 1
                return 0
            reason = str(getattr(m, "reason", ""))
            if "CRC" in reason:
                st["bad_crc"] += 1
            elif "prefix" in reason:
                st["garbage_chunks"] += 1
            elif "ignature" in reason:
                st["bad_signature"] += 1
            else:
                st["malformed"] += 1
            return 0
        st["rx_packets"] += 1
        if self.tap is not None:
            self.tap(bytes(m.get_msgbuf()))
        src_sys, src_comp = m.get_srcSystem(), m.get_srcComponent()
        if src_sys == self.system_id and src_comp == self.component_id:
            st["own_echo"] += 1
            return 0
        if self.signing_key is not None and msg_id not in UNSIGNED_ALLOWED and not m._signed:
            if m._header.incompat_flags & 1:
                st["bad_signature"] += 1
            else:
                st["unsigned_rejected"] += 1
            return 0
        handler = self._handlers.get(msg_id)
        if handler is None:
            st["ignored"] += 1
            return 0
        # addressing: 0 = broadcast
        ts = getattr(m, "target_system", None)
        if ts is None:
            ts = getattr(m, "target", None)
        if ts is not None and ts not in (0, self.system_id):
            st["wrong_target"] += 1
            return 0
        tc = getattr(m, "target_component", None)
        if tc is not None and tc not in (0, self.component_id):
            st["wrong_target"] += 1
            return 0
        try:
            return handler(m, src_sys, src_comp) or 0
        except Exception:  # a handler bug must not take the vehicle down
            st["handler_errors"] = st.get("handler_errors", 0) + 1
            log.exception("error handling %s", m.get_type())
            return 0

    # ------------------------------------------------------------------ handlers
    def _on_heartbeat(self, m, src_sys, src_comp):
        self.conventions.on_heartbeat(self._now_s, src_sys, self.params)

    def _on_set_mode(self, m, src_sys, src_comp):
        """SET_MODE: ArduPilot answers with a COMMAND_ACK for "command" 11 (the message id)."""
        result = self.commander.handle_set_mode(self._now_s, m.base_mode, m.custom_mode)
        if not self.conventions.streams_by_default:  # ArduPilot; PX4 sends no ACK for it
            self._replies.append(self.telemetry.command_ack(_SET_MODE, result, src_sys, src_comp))

    def _on_request_data_stream(self, m, src_sys, src_comp):
        """REQUEST_DATA_STREAM (ArduPilot stream groups, what MAVProxy sends); PX4 ignores it."""
        groups = self.conventions.data_streams
        ids = groups.get(int(m.req_stream_id))
        if not ids:
            self.stats["ignored"] += 1
            return
        rate = float(m.req_message_rate)
        interval_us = -1.0 if (m.start_stop == 0 or rate <= 0) else 1e6 / rate
        for mid in ids:
            self.scheduler.set_interval_us(mid, interval_us)

    def _on_ping(self, m, src_sys, src_comp):
        if m.target_system == 0:  # a request (a reply would target us)
            self._replies.append(self.telemetry.ping_reply(m.time_usec, m.seq, src_sys, src_comp))

    def _on_timesync(self, m, src_sys, src_comp):
        if m.tc1 == 0:
            now_ns = int(self._now_s * 1e9)
            self._replies.append(self.telemetry.timesync_reply(now_ns, m.ts1))

    def _on_ftp(self, m, src_sys, src_comp):
        payload = bytes(m.payload)
        opcode = payload[3] if len(payload) > 3 else 0
        err = _FTP_ERR_FILE_NOT_FOUND if opcode in _FTP_OPEN_OPCODES else _FTP_ERR_UNKNOWN_COMMAND
        self.stats["ftp_refused"] = self.stats.get("ftp_refused", 0) + 1
        self._replies.append(self.telemetry.ftp_nak(payload, src_sys, src_comp, err))

    def _on_command(self, m, src_sys, src_comp):
        self.stats["commands"] += 1
        cmd = int(m.command)
        if m.get_msgId() == _COMMAND_INT:
            frame = int(m.frame)
            global_frame = frame in (0, 3, 5, 6, 10, 11)
            scale = 1e-7 if global_frame else 1.0
            x = m.x * scale if global_frame else float(m.x)
            y = m.y * scale if global_frame else float(m.y)
            p = [m.param1, m.param2, m.param3, m.param4, x, y, m.z]
        else:
            p = [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7]
        problem = self.conventions.command_input_problem(cmd, p)
        if problem is not None:  # what the real autopilot refuses or dies on: never accepted
            self.stats["commands_refused_input"] = self.stats.get("commands_refused_input", 0) + 1
            self._text(SEV_ERROR, problem)
            result = MAV_RESULT_DENIED
        else:
            result = self._execute_command(cmd, p)
        self._replies.append(self.telemetry.command_ack(cmd, result, src_sys, src_comp))

    def _execute_command(self, cmd: int, p: list[float]) -> int:
        sched = self.scheduler
        if cmd in _MESSAGE_ID_COMMANDS:
            mid = _integer_param(p[0], _MAX_MESSAGE_ID)
            if mid is None:  # NaN, 1e30, -1, 32.5, 2**24 ...: no message has that id
                return MAV_RESULT_DENIED
            if cmd == _CMD_SET_MESSAGE_INTERVAL:  # the scheduler checks the interval
                ok = sched.set_interval_us(mid, p[1])
                return MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED
            if cmd == _CMD_GET_MESSAGE_INTERVAL:
                if mid > _MAX_REPORTED_MESSAGE_ID:  # MESSAGE_INTERVAL cannot name it
                    return MAV_RESULT_DENIED
                self._replies.append(self.telemetry.message_interval(mid, sched.interval_us(mid)))
                return MAV_RESULT_ACCEPTED
            return MAV_RESULT_ACCEPTED if sched.request_once(mid) else MAV_RESULT_DENIED
        if cmd == _CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            sched.request_once(tm.AUTOPILOT_VERSION)
            return MAV_RESULT_ACCEPTED
        return int(self.commander.handle_command(self._now_s, cmd, p, self._last_state))

    def _count_setpoint(self, accepted: bool, time_boot_ms: int | None) -> int:
        if not accepted:
            self.stats["setpoints_rejected"] += 1
            return 0
        self.stats["setpoints"] += 1
        if time_boot_ms is not None:
            if self._burst_tb_ms is not None and time_boot_ms == self._burst_tb_ms:
                self._echo_mode = self._burst_tb_ms != 0 or self._echo_mode
                self._answered = True
            elif not self._echo_mode:
                self._answered = True
        else:
            self._answered = True
        return 1

    def _on_set_attitude_target(self, m, src_sys, src_comp):
        q = m.q
        # quat_wxyz, body_rates_frd_radps, thrust_norm, type_mask, time_boot_ms
        sp = _new_attitude_setpoint(
            (q[0], q[1], q[2], q[3]),
            (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate),
            m.thrust,
            m.type_mask,
            m.time_boot_ms,
        )
        ok = self.commander.handle_setpoint(self._now_s, sp)
        return self._count_setpoint(ok, int(m.time_boot_ms))

    def _on_manual_control(self, m, src_sys, src_comp):
        def axis(v: int, invalid: float) -> float:
            return invalid if v == _INT16_MAX else v / 1000.0

        sp = ManualSetpoint(x=axis(m.x, 0.0), y=axis(m.y, 0.0), z=axis(m.z, 0.5), r=axis(m.r, 0.0))
        ok = self.commander.handle_setpoint(self._now_s, sp)
        return self._count_setpoint(ok, None)

    # -- parameters
    def _param_value_frame(self, index: int) -> bytes:
        pt = self.params
        name = pt.name_at(index)
        spec = pt.spec(name)
        value = pt.wire_value(name) if self.conventions.param_bytewise else pt[name]
        return self.telemetry.param_value(name, value, spec.param_type, len(pt), index)

    def _on_param_request_list(self, m, src_sys, src_comp):
        self._param_queue = deque(range(len(self.params)))

    def _on_param_request_read(self, m, src_sys, src_comp):
        pt = self.params
        idx = int(m.param_index)
        if idx >= 0:
            if idx >= len(pt):
                self._param_rejected(f"param index {idx} out of range")
                return
        else:
            name = _param_name(m.param_id)
            if name not in pt:
                self._param_rejected(f"unknown parameter {name}")
                return
            idx = pt.index_of(name)
        self._replies.append(self._param_value_frame(idx))

    def _on_param_set(self, m, src_sys, src_comp):
        pt = self.params
        name = _param_name(m.param_id)
        if name not in pt:  # no PARAM_VALUE: there is none to echo (PX4 and ArduPilot alike)
            self._param_rejected(f"unknown parameter {name}")
            return
        spec = pt.spec(name)
        raw = float(m.param_value)
        bytewise = self.conventions.param_bytewise
        if bytewise and spec.param_type == MAV_PARAM_TYPE_INT32 and 1 <= int(m.param_type) <= 8:
            value = decode_wire(MAV_PARAM_TYPE_INT32, raw)
        else:
            value = raw
        try:
            pt.set(name, value)
        except ParamError as exc:  # NaN, out of bounds ...: the echo carries the kept value
            self._param_rejected(f"param set rejected: {exc}")
        self._replies.append(self._param_value_frame(pt.index_of(name)))

    def _param_rejected(self, reason: str) -> None:
        self.stats["params_rejected"] = self.stats.get("params_rejected", 0) + 1
        self._text(SEV_WARNING, reason)

    # -- missions
    def _on_mission(self, m, src_sys, src_comp):
        """The mission protocol for a vehicle that stores no mission, geofence or rally points
        (it flies offboard): a download is an empty list (MISSION_COUNT 0), an upload of any
        item is refused with MISSION_ACK NO_SPACE (of zero items, or a clear, accepted), and
        items or item requests outside a transfer are out of sequence. Unknown mission types
        are UNSUPPORTED. Refusals are counted (``mission_refused``)."""
        msg_id = m.get_msgId()
        mtype = int(getattr(m, "mission_type", 0))
        if mtype not in _MISSION_TYPES and not (
            msg_id == _MISSION_CLEAR_ALL and mtype == _MISSION_TYPE_ALL
        ):
            result = _MISSION_UNSUPPORTED
        elif msg_id == _MISSION_REQUEST_LIST:
            self._replies.append(self.telemetry.mission_count(0, mtype, src_sys, src_comp))
            return
        elif msg_id == _MISSION_COUNT:
            result = _MISSION_ACCEPTED if int(m.count) == 0 else _MISSION_NO_SPACE
        elif msg_id == _MISSION_CLEAR_ALL:
            result = _MISSION_ACCEPTED
        else:  # MISSION_ITEM(_INT), MISSION_REQUEST(_INT): no transfer is in progress
            result = _MISSION_INVALID_SEQUENCE
        self._replies.append(self.telemetry.mission_ack(result, mtype, src_sys, src_comp))

    # ------------------------------------------------------------------ output
    def _text(self, severity: int, text: str) -> None:
        self._replies.append(self.telemetry.statustext(severity, text))

    def _send(self, frames: list[bytes]) -> None:
        if not frames:
            return
        st = self.stats
        st["tx_packets"] += len(frames)
        if self.tap is not None:
            for f in frames:
                self.tap(f)
        datagram = b"".join(frames)
        # the usual burst fits one datagram; a bigger one is split between frames
        datagrams = [datagram] if len(datagram) <= MAX_DATAGRAM else _split_datagrams(frames)
        for d in datagrams:
            st["tx_bytes"] += len(d)
            for link in self.links:
                link.send(d)

    def _take_replies(self) -> list[bytes]:
        """Queued replies plus the next PARAM_VALUEs of a running parameter list (emptied)."""
        frames = self._replies
        self._replies = []
        for _ in range(min(PARAMS_PER_BURST, len(self._param_queue))):
            frames.append(self._param_value_frame(self._param_queue.popleft()))
        return frames

    def flush(self) -> None:
        """Send queued replies now (outside the tick loop)."""
        self._send(self._take_replies())

    def publish(
        self,
        now_s: float,
        state: VehicleState,
        readings: SensorReadings | None = None,
        crashed: bool = False,
        resend: bool = False,
    ) -> None:
        """Send queued replies, then HEARTBEAT (if due or on a change) and every due stream.

        ``resend=True`` (lockstep start, waiting for a late controller): send queued replies and
        the previous burst's telemetry again, byte for byte, without advancing the schedule.
        """
        self._now_s = now_s
        if resend:
            frames = self._replies
            self._replies = []
            self._send(frames + self._last_burst)
            return
        self._last_state = state
        c = self.commander
        if c.statustexts:
            for sev, text in c.pop_statustexts():
                self._text(sev, text)
        if c.change_seq != self._seen_change_seq:
            self._seen_change_seq = c.change_seq
            self.scheduler.force(tm.HEARTBEAT)
        if now_s >= self._next_report_s:
            self._next_report_s = now_s + self.report_interval_s
            self._report_drops()
        self.telemetry.update_readings(now_s, readings)
        frames = self._take_replies()
        due = self.scheduler.due(now_s)
        burst = self.telemetry.encode(due, now_s, state)
        self._last_burst = burst
        frames.extend(burst)
        self._last_burst_had_clock = bool(due) and due[-1] == tm.LOCAL_POSITION_NED
        if self._last_burst_had_clock:
            self._burst_tb_ms = int(now_s * 1000.0 + 0.5) & 0xFFFFFFFF
            self._answered = False
        self._send(frames)

    def announce_power_off(self) -> None:
        """Send queued replies and a HEARTBEAT now (the run's last frames): after
        :meth:`Commander.power_off` it says MAV_STATE_POWEROFF. Nothing before the first burst."""
        if self._last_state is None or not self.links:
            return
        self._seen_change_seq = self.commander.change_seq
        heartbeat = self.telemetry.encode([tm.HEARTBEAT], self._now_s, self._last_state)
        self._send(self._take_replies() + heartbeat)

    def _report_drops(self) -> None:
        total = sum(self.stats[k] for k in DROP_COUNTERS)
        if total == self._reported_drops:
            return
        self._reported_drops = total
        parts = [f"{k} {self.stats[k]}" for k in DROP_COUNTERS if self.stats[k]]
        line = "mavlink rx dropped: " + ", ".join(parts)
        log.info(line)
        self._text(SEV_NOTICE, line[:50])

    # ------------------------------------------------------------------ lockstep
    def wait_for_setpoint(self, now_s: float, timeout_wall_s: float) -> bool:
        """Block (in select) until a setpoint answers the last burst, or the wall timeout.

        A setpoint answers the burst when its time_boot_ms echoes the burst's; until the peer has
        been seen echoing, any accepted setpoint counts (e.g. MAVSDK). Other input is dispatched
        while waiting. Returns False on timeout.
        """
        self.poll(now_s)
        if self._answered:
            return True
        # Busy-poll first: the answer usually comes within a few hundred microseconds, and
        # blocking would let this CPU halt. On a VM a halted vCPU is slow to wake and comes back
        # with cold caches: spinning measured 1.5-1.8x faster lockstep here. sched_yield keeps
        # the spin harmless when the controller shares our CPU.
        spin_until = time.monotonic() + min(self.spin_wall_s, timeout_wall_s)
        while time.monotonic() < spin_until:
            self.poll(now_s)
            if self._answered:
                return True
            os.sched_yield()
        deadline = time.monotonic() + timeout_wall_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return False
            fds = [fd for link in self.links for fd in link.filenos()]
            try:
                ready, _, _ = select.select(fds, [], [], remaining)
            except (OSError, ValueError):
                ready = fds
                time.sleep(min(remaining, 0.001))
            if ready:
                self.poll(now_s)
                if self._answered:
                    return True

    def mark_answered(self) -> None:
        """Lockstep: count the last burst as answered (a simulated link fault withheld or
        dropped the exchange, so no answer can come)."""
        self._answered = True

    def clock_stream_pending(self) -> bool:
        """LOCAL_POSITION_NED (the lockstep clock) is now scheduled but was not in the last
        burst: an autopilot that streams only on request (ArduPilot) was just asked for it."""
        return (
            not self._last_burst_had_clock
            and self.scheduler.intervals.get(tm.LOCAL_POSITION_NED) is not None
        )

    def setpoints_received(self) -> int:
        """Accepted setpoints (SET_ATTITUDE_TARGET + MANUAL_CONTROL) since start."""
        return self.stats["setpoints"]

    def collect_link_counters(self) -> None:
        """Add the links' own counters (UDP junk senders ...) to :attr:`stats` as
        ``link_<name>``, summed over the links (done by :meth:`close`)."""
        totals: dict[str, int] = {}
        for link in self.links:
            for name, value in link.counters().items():  # Link.counters: {} by default
                totals[f"link_{name}"] = totals.get(f"link_{name}", 0) + value
        self.stats.update(totals)

    def close(self) -> None:
        self.collect_link_counters()
        for link in self.links:
            with contextlib.suppress(OSError):
                link.close()
        self.links = []

    def __enter__(self) -> VehicleServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _integer_param(value: float, max_value: int) -> int | None:
    """A command parameter that stands for an integer (an id, an index): the integer if the
    value is one in [0, max_value], else None (NaN, +-inf, fractions, out of range)."""
    if not (0 <= value <= max_value) or value != math.floor(value):
        return None  # (NaN fails the comparison)
    return int(value)


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]
