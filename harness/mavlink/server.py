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

The class is assembled from mixins, one concern each: :mod:`harness.mavlink.server_input`
(parse, drop, dispatch), :mod:`harness.mavlink.server_handlers` (what each message does),
:mod:`harness.mavlink.server_params` (the parameter protocol), :mod:`harness.mavlink.server_output`
(replies, bursts, the lockstep wait); the numbers live in :mod:`harness.mavlink.server_constants`.
``VehicleServer`` keeps the state (``__init__``, the handler table) and the link lifecycle.
Every name this module had before the split is still importable from here.
"""

from __future__ import annotations

import contextlib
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
from harness.mavlink.server_constants import (
    _CMD_GET_MESSAGE_INTERVAL,
    _CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    _CMD_REQUEST_MESSAGE,
    _CMD_SET_MESSAGE_INTERVAL,
    _COMMAND_INT,
    _COMMAND_LONG,
    _FILE_TRANSFER_PROTOCOL,
    _FTP_ERR_FILE_NOT_FOUND,
    _FTP_ERR_UNKNOWN_COMMAND,
    _FTP_OPEN_OPCODES,
    _HEARTBEAT,
    _INT16_MAX,
    _MANUAL_CONTROL,
    _MAX_MESSAGE_ID,
    _MAX_REPORTED_MESSAGE_ID,
    _MESSAGE_ID_COMMANDS,
    _MISSION_ACCEPTED,
    _MISSION_CLEAR_ALL,
    _MISSION_COUNT,
    _MISSION_INVALID_SEQUENCE,
    _MISSION_ITEM,
    _MISSION_ITEM_INT,
    _MISSION_MESSAGES,
    _MISSION_NO_SPACE,
    _MISSION_REQUEST,
    _MISSION_REQUEST_INT,
    _MISSION_REQUEST_LIST,
    _MISSION_TYPE_ALL,
    _MISSION_TYPES,
    _MISSION_UNSUPPORTED,
    _PARAM_REQUEST_LIST,
    _PARAM_REQUEST_READ,
    _PARAM_SET,
    _PING,
    _REQUEST_DATA_STREAM,
    _SET_ATTITUDE_TARGET,
    _SET_MODE,
    _SET_POSITION_TARGET_GLOBAL_INT,
    _SET_POSITION_TARGET_LOCAL_NED,
    _TIMESYNC,
    DROP_COUNTERS,
    MAX_DATAGRAM,
    PARAMS_PER_BURST,
    SEV_ERROR,
    SEV_INFO,
    SEV_NOTICE,
    SEV_WARNING,
)
from harness.mavlink.server_handlers import (
    MessageHandlers,
    _integer_param,
    _new_attitude_setpoint,
)
from harness.mavlink.server_input import InputDispatch, _allow_all, log
from harness.mavlink.server_output import OutputAndLockstep, _split_datagrams
from harness.mavlink.server_params import ParamProtocol, _param_name
from harness.mavlink.telemetry import StreamScheduler, TelemetryEncoder
from harness.mavlink.urls import DEFAULT_LINK_URLS, open_link
from harness.mavlink.wire import Framer
from harness.sensors.readings import SensorReadings
from link_protocol.datagram import UNSIGNED_ALLOWED, DatagramParser, Signing

#: re-exported: every name this module had before the split (tests import the private ones)
__all__ = [
    "DEFAULT_LINK_URLS",
    "DROP_COUNTERS",
    "MAV_PARAM_TYPE_INT32",
    "MAV_RESULT_ACCEPTED",
    "MAV_RESULT_DENIED",
    "MAX_DATAGRAM",
    "PARAMS_PER_BURST",
    "SEV_ERROR",
    "SEV_INFO",
    "SEV_NOTICE",
    "SEV_WARNING",
    "UNSIGNED_ALLOWED",
    "_CMD_GET_MESSAGE_INTERVAL",
    "_CMD_REQUEST_AUTOPILOT_CAPABILITIES",
    "_CMD_REQUEST_MESSAGE",
    "_CMD_SET_MESSAGE_INTERVAL",
    "_COMMAND_INT",
    "_COMMAND_LONG",
    "_FILE_TRANSFER_PROTOCOL",
    "_FTP_ERR_FILE_NOT_FOUND",
    "_FTP_ERR_UNKNOWN_COMMAND",
    "_FTP_OPEN_OPCODES",
    "_HEARTBEAT",
    "_INT16_MAX",
    "_MANUAL_CONTROL",
    "_MAX_MESSAGE_ID",
    "_MAX_REPORTED_MESSAGE_ID",
    "_MESSAGE_ID_COMMANDS",
    "_MISSION_ACCEPTED",
    "_MISSION_CLEAR_ALL",
    "_MISSION_COUNT",
    "_MISSION_INVALID_SEQUENCE",
    "_MISSION_ITEM",
    "_MISSION_ITEM_INT",
    "_MISSION_MESSAGES",
    "_MISSION_NO_SPACE",
    "_MISSION_REQUEST",
    "_MISSION_REQUEST_INT",
    "_MISSION_REQUEST_LIST",
    "_MISSION_TYPES",
    "_MISSION_TYPE_ALL",
    "_MISSION_UNSUPPORTED",
    "_PARAM_REQUEST_LIST",
    "_PARAM_REQUEST_READ",
    "_PARAM_SET",
    "_PING",
    "_REQUEST_DATA_STREAM",
    "_SET_ATTITUDE_TARGET",
    "_SET_MODE",
    "_TIMESYNC",
    "AttitudeSetpoint",
    "Commander",
    "DatagramParser",
    "Framer",
    "InputDispatch",
    "Link",
    "ManualSetpoint",
    "MessageHandlers",
    "OutputAndLockstep",
    "ParamError",
    "ParamProtocol",
    "ParameterTable",
    "SensorReadings",
    "Signing",
    "StreamScheduler",
    "TelemetryEncoder",
    "VehicleServer",
    "VehicleState",
    "_allow_all",
    "_integer_param",
    "_new_attitude_setpoint",
    "_param_name",
    "_split_datagrams",
    "decode_wire",
    "deque",
    "fast_constructor",
    "log",
    "mavlink",
    "open_link",
    "tm",
]  # fmt: skip


class VehicleServer(InputDispatch, MessageHandlers, ParamProtocol, OutputAndLockstep):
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
        self.tap = tap  # (before the decoders: without a tap they decode setpoints light)
        self._parsers = [self._new_decoder() for _ in self.links]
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
        #: f(now_s, src_system, mav_type) for every HEARTBEAT from another system (failsafes)
        self.heartbeat_listeners: list = []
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
            _SET_POSITION_TARGET_LOCAL_NED: self._on_set_position_target,
            _SET_POSITION_TARGET_GLOBAL_INT: self._on_set_position_target,
            _FILE_TRANSFER_PROTOCOL: self._on_ftp,
            _TIMESYNC: self._on_timesync,
            **dict.fromkeys(_MISSION_MESSAGES, self._on_mission),
        }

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
