"""Fast MAVLink 2 framing for the vehicle's outgoing messages.

pymavlink's ``MAVLink_message.pack`` builds a header object, a bytearray and a Python CRC object
per message. For the telemetry hot path we build the frame directly: the payload comes from the
message class's own ``struct.Struct`` (wire order, arrays flattened), the CRC from pymavlink's
``x25crc`` (which uses ``fastcrc`` when installed), and signing is the endpoint's
:class:`~link_protocol.datagram.Signing` (pymavlink's ``sign_packet`` layout: link id, 48-bit
timestamp in 10 us units since 2015-01-01, first 6 bytes of SHA-256(key + frame); the timestamp
``max(last + 1, now)``). Tests check the bytes against pymavlink's own packer.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

# One CRC, one datagram decoder and one signing state for both ends of the link (link_protocol,
# shared with the controller; see docs/architecture.md).
from link_protocol.datagram import Signing, signing_timestamp_now  # noqa: F401 - re-export
from link_protocol.datagram import crc16 as _crc

_HDR = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, msgid lo16, hi8
_CRC = struct.Struct("<H")


class MessageType:
    """Pre-computed facts for packing one message type."""

    __slots__ = ("crc_extra", "msg_id", "name", "struct", "tail")

    def __init__(self, msg_cls: type) -> None:
        self.msg_id = int(msg_cls.id)
        self.crc_extra = int(msg_cls.crc_extra)
        self.struct = msg_cls.unpacker  # struct.Struct in wire order
        self.name = msg_cls.msgname
        self.tail = bytes([self.crc_extra])


_TYPES: dict[int, MessageType] = {}


def message_type(msg_id: int) -> MessageType:
    t = _TYPES.get(msg_id)
    if t is None:
        t = _TYPES[msg_id] = MessageType(mavlink.mavlink_map[msg_id])
    return t


class Framer:
    """Frames payloads as MAVLink 2 packets from one (system, component); signed with
    ``signing`` (the endpoint's one :class:`Signing`, shared with its parsers) if given."""

    def __init__(
        self, system_id: int = 1, component_id: int = 1, signing: Signing | None = None
    ) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.seq = 0
        self.signing = signing

    def pack(self, mtype: MessageType, *values) -> bytes:
        """Frame one message; ``values`` in wire order with arrays flattened."""
        payload = mtype.struct.pack(*values).rstrip(b"\x00") or b"\x00"  # MAVLink 2 truncation
        n = len(payload)
        signing = self.signing
        msg_id = mtype.msg_id
        hdr = _HDR.pack(
            0xFD,
            n,
            0 if signing is None else 1,
            0,
            self.seq,
            self.system_id,
            self.component_id,
            msg_id & 0xFFFF,
            msg_id >> 16,
        )
        self.seq = (self.seq + 1) & 0xFF
        body = hdr + payload
        frame = body + _CRC.pack(_crc(body[1:] + mtype.tail))
        return frame if signing is None else signing.sign(frame)


#: CRC_EXTRA of every message the vehicle's dialect knows, as the byte the CRC runs over
_CRC_EXTRA: dict[int, bytes] = {i: bytes([c.crc_extra]) for i, c in mavlink.mavlink_map.items()}


def starts_with_frame(data: bytes) -> bool:
    """Whether ``data`` begins with a whole MAVLink 1 or 2 frame of a message of the dialect
    with a correct CRC: what a MAVLink peer sends and random bytes almost never are (a UDP link
    tells its clients from junk senders by it; signatures are the server's business)."""
    n = len(data)
    if n < 8:
        return False
    magic = data[0]
    if magic == 0xFD:  # MAVLink 2: 10-byte header, msgid in bytes 7-9
        if n < 12:
            return False
        end = 10 + data[1]
        msg_id = data[7] | (data[8] << 8) | (data[9] << 16)
    elif magic == 0xFE:  # MAVLink 1: 6-byte header, msgid in byte 5
        end = 6 + data[1]
        msg_id = data[5]
    else:
        return False
    extra = _CRC_EXTRA.get(msg_id)
    if extra is None or n < end + 2:
        return False
    return _crc(data[1:end] + extra) == data[end] | (data[end + 1] << 8)
