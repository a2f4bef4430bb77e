"""Fast MAVLink 2 framing for the vehicle's outgoing messages.

pymavlink's ``MAVLink_message.pack`` builds a header object, a bytearray and a Python CRC object
per message. For the telemetry hot path we build the frame directly: the payload comes from the
message class's own ``struct.Struct`` (wire order, arrays flattened), the CRC from pymavlink's
``x25crc`` (which uses ``fastcrc`` when installed), and signing follows pymavlink's
``sign_packet`` byte for byte (link id, 48-bit timestamp in 10 us units since 2015-01-01,
first 6 bytes of SHA-256(key + frame)). Tests check the bytes against pymavlink's own packer.
"""

from __future__ import annotations

import hashlib
import struct
import time
from operator import itemgetter

from pymavlink.dialects.v20 import common as mavlink

try:  # pymavlink picks fastcrc when available; use the raw function to skip the object
    import fastcrc

    _mcrf4xx = fastcrc.crc16.mcrf4xx

    def _crc(buf: bytes) -> int:
        return _mcrf4xx(buf, 0xFFFF)

except Exception:  # pragma: no cover - fallback without fastcrc

    def _crc(buf: bytes) -> int:
        return mavlink.x25crc(buf).crc


_SIGN_EPOCH_S = 1420070400  # 2015-01-01, MAVLink signing timestamp epoch
_HDR = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, msgid lo16, hi8
_CRC = struct.Struct("<H")
_SIGN = struct.Struct("<BQ")


def signing_timestamp_now() -> int:
    """MAVLink signing timestamp for the current wall time (10 us units since 2015)."""
    return int((max(time.time(), _SIGN_EPOCH_S) - _SIGN_EPOCH_S) * 100_000)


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
    """Frames payloads as MAVLink 2 packets from one (system, component), optionally signed."""

    def __init__(
        self,
        system_id: int = 1,
        component_id: int = 1,
        signing_key: bytes | None = None,
        link_id: int = 0,
        initial_timestamp: int | None = None,
    ) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.seq = 0
        self.signing_key = signing_key
        self.link_id = link_id
        self.timestamp = signing_timestamp_now() if initial_timestamp is None else initial_timestamp
        self.packets = 0

    def pack(self, mtype: MessageType, *values) -> bytes:
        """Frame one message; ``values`` in wire order with arrays flattened."""
        payload = mtype.struct.pack(*values).rstrip(b"\x00") or b"\x00"  # MAVLink 2 truncation
        n = len(payload)
        signed = self.signing_key is not None
        msg_id = mtype.msg_id
        hdr = _HDR.pack(
            0xFD,
            n,
            1 if signed else 0,
            0,
            self.seq,
            self.system_id,
            self.component_id,
            msg_id & 0xFFFF,
            msg_id >> 16,
        )
        self.seq = (self.seq + 1) & 0xFF
        self.packets += 1
        body = hdr + payload
        frame = body + _CRC.pack(_crc(body[1:] + mtype.tail))
        if signed:
            frame += _SIGN.pack(self.link_id, self.timestamp)[:7]
            frame += hashlib.sha256(self.signing_key + frame).digest()[:6]
            self.timestamp += 1
        return frame

    def pack_msg(self, msg) -> bytes:
        """Frame a pymavlink message object (slow path, for rare messages): uses its own pack."""
        mav = mavlink.MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
        mav.seq = self.seq
        if self.signing_key is not None:
            mav.signing.secret_key = self.signing_key
            mav.signing.sign_outgoing = True
            mav.signing.link_id = self.link_id
            mav.signing.timestamp = self.timestamp
        out = msg.pack(mav)
        self.seq = (self.seq + 1) & 0xFF
        self.packets += 1
        if self.signing_key is not None:
            self.timestamp = mav.signing.timestamp
        return out


# ---------------------------------------------------------------- fast receive path
class _FrameType:
    """What decoding one message id needs, computed once from pymavlink's message class."""

    __slots__ = ("base", "cls", "crc_extra", "getter", "names", "size", "slices", "unpack")

    def __init__(self, cls) -> None:
        self.cls = cls
        self.crc_extra = bytes([cls.crc_extra])
        self.size = cls.unpacker.size
        self.unpack = cls.unpacker.unpack
        lengths = list(cls.lengths)
        self.names = tuple(cls.fieldnames)
        simple = sum(lengths) == len(lengths) and "char" not in cls.fieldtypes
        # scalar fields only: one C-level reorder from wire order to declaration order
        self.getter = itemgetter(*cls.orders) if simple and len(cls.orders) > 1 else None
        # (start, length) in the flat unpacked tuple of every field, in declaration order
        starts = [sum(lengths[:o]) for o in range(len(lengths))]
        self.slices = tuple((starts[o], lengths[o]) for o in cls.orders)
        proto = cls.__new__(cls)
        mavlink.MAVLink_message.__init__(proto, cls.id, cls.msgname)
        proto._fieldnames = cls.fieldnames
        proto._instance_field = cls.instance_field
        proto._instance_offset = cls.instance_offset
        self.base = dict(proto.__dict__)


_FRAME_TYPES: dict[int, _FrameType | None] = {}


def _frame_type(msg_id: int) -> _FrameType | None:
    t = _FRAME_TYPES.get(msg_id)
    if t is None and msg_id not in _FRAME_TYPES:
        cls = mavlink.mavlink_map.get(msg_id)
        t = _FRAME_TYPES[msg_id] = _FrameType(cls) if cls is not None else None
    return t


def decode_datagram(mav: mavlink.MAVLink, data: bytes) -> list:
    """``mav.parse_buffer(data)`` for one whole UDP datagram, without the byte-wise state machine.

    Unsigned MAVLink 2 frames of known ids with a good CRC are decoded straight from the datagram
    with the message class's own ``struct`` unpacker into the same message object pymavlink's
    ``decode`` builds (fields, header, ``_msgbuf``, ``_crc``). Anything else (MAVLink 1, signed
    frames, unknown ids, bad CRC, garbage, truncation) and any parser with signing, a callback or
    buffered bytes go to ``mav.parse_buffer`` from that byte on, so bad data is reported exactly
    as before. (The same decoder as ``controllers.link.connection.DatagramParser``; the two
    packages do not import each other.)
    """
    if mav.signing.secret_key is not None or mav.callback is not None or mav.buf_len() > 0:
        return mav.parse_buffer(data) or []
    out = []
    header = mavlink.MAVLink_header
    new = object.__new__
    n = len(data)
    i = 0
    while i + 12 <= n and data[i] == 0xFD and data[i + 2] == 0:
        plen = data[i + 1]
        end = i + 12 + plen
        if end > n:
            break
        msg_id = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        ft = _FRAME_TYPES[msg_id] if msg_id in _FRAME_TYPES else _frame_type(msg_id)
        if ft is None:
            break
        crc = data[end - 2] | (data[end - 1] << 8)
        if _crc(data[i + 1 : end - 2] + ft.crc_extra) != crc:
            break
        size = ft.size
        payload = data[i + 10 : end - 2]
        if plen < size:
            payload += bytes(size - plen)
        elif plen > size:
            payload = payload[:size]
        t = ft.unpack(payload)
        d = ft.base.copy()
        if ft.getter is not None:
            d.update(zip(ft.names, ft.getter(t), strict=True))
        else:
            for name, (start, length) in zip(ft.names, ft.slices, strict=True):
                v = t[start]
                if length != 1 and not isinstance(v, bytes):
                    v = list(t[start : start + length])
                elif isinstance(v, bytes):
                    v = v.rstrip(b"\x00")
                d[name] = v
        msgbuf = bytearray(data[i:end])
        d["_msgbuf"] = msgbuf
        d["_payload"] = msgbuf[6:-2]
        d["_crc"] = crc
        h = new(header)
        h.__dict__ = {
            "mlen": plen,
            "seq": data[i + 4],
            "srcSystem": data[i + 5],
            "srcComponent": data[i + 6],
            "msgId": msg_id,
            "incompat_flags": 0,
            "compat_flags": data[i + 3],
        }  # MAVLink_header's attributes, as its __init__ sets them
        d["_header"] = h
        m = new(ft.cls)
        m.__dict__ = d
        out.append(m)
        i = end
    if i:
        mav.total_bytes_received += i
        mav.total_packets_received += len(out)
    if i < n:
        rest = mav.parse_buffer(data[i:] if i else data)
        if rest:
            out.extend(rest)
    return out
