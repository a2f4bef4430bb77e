"""Encoders of the vehicle's replies (COMMAND_ACK, MISSION_ACK/COUNT, STATUSTEXT, PARAM_VALUE,
PING, TIMESYNC, MESSAGE_INTERVAL, the MAVFTP NAK); COMMAND_ACK and MISSION_ACK count every
refusal in the server's stats.

A mixin of :class:`~harness.mavlink.telemetry.TelemetryEncoder`; split off so that the
replies' layouts read apart from the streams'.
"""

from __future__ import annotations

from harness.mavlink.message_ids import (
    COMMAND_ACK,
    FILE_TRANSFER_PROTOCOL,
    MESSAGE_INTERVAL,
    MISSION_ACK,
    MISSION_COUNT,
    PARAM_VALUE,
    PING,
    STATUSTEXT,
    TIMESYNC,
)

#: MAV_RESULT -> the server's counter of commands answered that way (all but ACCEPTED)
_REFUSED_COUNTERS = {
    1: "commands_temporarily_rejected",
    2: "commands_denied",
    3: "commands_unsupported",
    4: "commands_failed",
}


class ReplyEncoders:
    """Replies to requests, not streams (mixin of
    :class:`~harness.mavlink.telemetry.TelemetryEncoder`)."""

    # -- replies (not streams) --------------------------------------------------------------
    def command_ack(self, command: int, result: int, target_system: int, target_component: int):
        """COMMAND_ACK; every result but ACCEPTED is counted in the server's stats (e.g.
        ``commands_denied``), whichever handler refused the command."""
        refused = _REFUSED_COUNTERS.get(result)
        if refused is not None:
            self.stats[refused] = self.stats.get(refused, 0) + 1
        return self.framer.pack(
            self._t[COMMAND_ACK], command, result, 0, 0, target_system, target_component
        )

    def mission_ack(self, result: int, mission_type: int, target_system: int, target_comp: int):
        """MISSION_ACK (MAV_MISSION_RESULT ``result``); all but ACCEPTED counted as
        ``mission_refused``."""
        if result != 0:
            self.stats["mission_refused"] = self.stats.get("mission_refused", 0) + 1
        return self.framer.pack(
            self._t[MISSION_ACK], target_system, target_comp, result, mission_type
        )

    def mission_count(self, count: int, mission_type: int, target_system: int, target_comp: int):
        return self.framer.pack(
            self._t[MISSION_COUNT], count, target_system, target_comp, mission_type
        )

    def statustext(self, severity: int, text: str) -> bytes:
        raw = text.encode("utf-8", "replace")[:50]
        return self.framer.pack(self._t[STATUSTEXT], severity, raw, 0, 0)

    def param_value(self, name: str, wire_value: float, ptype: int, count: int, index: int):
        return self.framer.pack(
            self._t[PARAM_VALUE], wire_value, count, index, name.encode("ascii"), ptype
        )

    def ping_reply(self, time_usec: int, seq: int, target_system: int, target_component: int):
        return self.framer.pack(self._t[PING], time_usec, seq, target_system, target_component)

    def timesync_reply(self, tc1_ns: int, ts1: int) -> bytes:
        return self.framer.pack(self._t[TIMESYNC], tc1_ns, ts1)

    def message_interval(self, msg_id: int, interval_us: int) -> bytes:
        return self.framer.pack(self._t[MESSAGE_INTERVAL], interval_us, msg_id)

    def ftp_nak(self, req_payload: bytes, target_system: int, target_component: int, err: int):
        """FILE_TRANSFER_PROTOCOL NAK (opcode 129) for the request in ``req_payload``."""
        seq = (req_payload[0] | (req_payload[1] << 8)) if len(req_payload) >= 2 else 0
        session = req_payload[2] if len(req_payload) > 2 else 0
        req_opcode = req_payload[3] if len(req_payload) > 3 else 0
        body = bytearray(251)
        nseq = (seq + 1) & 0xFFFF
        body[0], body[1] = nseq & 0xFF, nseq >> 8
        body[2] = session
        body[3] = 129  # NAK
        body[4] = 1  # size: one error byte
        body[5] = req_opcode
        body[12] = err
        return self.framer.pack(
            self._t[FILE_TRANSFER_PROTOCOL], 0, target_system, target_component, *body
        )
