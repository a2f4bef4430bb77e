"""MAVLink 2 framing of outgoing messages, for both ends of the link: the vehicle's telemetry
(:class:`Framer`, one per endpoint, from :mod:`harness.mavlink.wire`) and ``fly``'s setpoints
(:class:`controllers.link.connection.SetpointFramer`, on pymavlink's sequence counter).

Why not pymavlink's ``MAVLink_message.pack``: it builds a header object, a bytearray and a Python
CRC object per message. Here the frame is built directly: the payload from the message class's
own ``struct.Struct`` (wire order, arrays flattened), truncated as MAVLink 2 requires, the CRC
from :func:`link_protocol.datagram.crc16` over the frame and the CRC_EXTRA byte, and signing by
the endpoint's :class:`~link_protocol.datagram.Signing` (pymavlink's ``sign_packet`` layout:
link id, 48-bit timestamp in 10 us units since 2015-01-01, first 6 bytes of SHA-256(key +
frame); the timestamp ``max(last + 1, now)``). Tests check the bytes against pymavlink's packer.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

from link_protocol.datagram import Signing, crc16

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
    """The :class:`MessageType` of a message of the common dialect, made once."""
    t = _TYPES.get(msg_id)
    if t is None:
        t = _TYPES[msg_id] = MessageType(mavlink.mavlink_map[msg_id])
    return t


def frame_v2(
    mtype: MessageType,
    payload: bytes,
    seq: int,
    system_id: int,
    component_id: int,
    signing: Signing | None = None,
) -> bytes:
    """One MAVLink 2 frame of ``payload`` (the packed fields, not yet truncated) with sequence
    number ``seq`` (0..255) from (``system_id``, ``component_id``); signed if ``signing``."""
    payload = payload.rstrip(b"\x00") or b"\x00"  # MAVLink 2 truncation, >= 1 byte
    msg_id = mtype.msg_id
    hdr = _HDR.pack(
        0xFD,
        len(payload),
        0 if signing is None else 1,  # incompat_flags: MAVLINK_IFLAG_SIGNED
        0,
        seq,
        system_id,
        component_id,
        msg_id & 0xFFFF,
        msg_id >> 16,
    )
    body = hdr + payload
    frame = body + _CRC.pack(crc16(body[1:] + mtype.tail))
    return frame if signing is None else signing.sign(frame)


class Framer:
    """Frames payloads as MAVLink 2 packets from one (system, component) with its own sequence
    counter; signed with ``signing`` (the endpoint's one :class:`Signing`, shared with its
    parsers) if given."""

    def __init__(
        self, system_id: int = 1, component_id: int = 1, signing: Signing | None = None
    ) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.seq = 0
        self.signing = signing

    def pack(self, mtype: MessageType, *values) -> bytes:
        """Frame one message; ``values`` in wire order with arrays flattened."""
        frame = frame_v2(
            mtype,
            mtype.struct.pack(*values),
            self.seq,
            self.system_id,
            self.component_id,
            self.signing,
        )
        self.seq = (self.seq + 1) & 0xFF
        return frame
