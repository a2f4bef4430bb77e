"""A whole-datagram MAVLink 2 decoder: pymavlink's ``parse_buffer`` without its byte-wise loop.

Protocol-only code that depends on pymavlink and nothing else of ours, so both ends of the link
use it: the ``fly`` link layer (:mod:`controllers.link.session`) and the simulated vehicle's
endpoint (:mod:`harness.mavlink.server`). It is the one place where ``harness`` imports from
``controllers`` (see docs/architecture.md).
"""

from __future__ import annotations

import sys
from operator import itemgetter

from pymavlink.generator.mavcrc import x25crc

try:  # pymavlink's own CRC uses fastcrc when installed; call the raw function, skip the object
    import fastcrc as _fastcrc

    _mcrf4xx = _fastcrc.crc16.mcrf4xx

    def crc16(buf: bytes) -> int:
        """MAVLink's CRC-16/MCRF4XX of ``buf``."""
        return _mcrf4xx(buf, 0xFFFF)

except Exception:  # pragma: no cover - without fastcrc

    def crc16(buf: bytes) -> int:
        """MAVLink's CRC-16/MCRF4XX of ``buf``."""
        return x25crc(buf).crc


_MAGIC_V2 = 0xFD
_HEADER_V2 = 10


def _one(index: int):
    """``itemgetter`` for one index that still returns a tuple (as it does for several)."""

    def get(t: tuple) -> tuple:
        return (t[index],)

    return get


class LightMessage:
    """A decoded frame as our own code reads it: the fields as attributes and the accessors
    ``get_type``, ``get_msgId``, ``get_srcSystem``, ``get_srcComponent`` — not the rest of a
    pymavlink message (``_msgbuf``, ``_header``, ``to_dict`` ...), whose construction was most of
    the decoding cost. Only for the ids a :class:`DatagramParser` is asked to decode ``light``.
    """

    _msgname = ""
    _msg_id = -1

    def get_type(self) -> str:
        return self._msgname

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink's name
        return self._msg_id

    def get_srcSystem(self) -> int:  # noqa: N802 - pymavlink's name
        return self._src_system

    def get_srcComponent(self) -> int:  # noqa: N802 - pymavlink's name
        return self._src_component

    def __repr__(self) -> str:
        return f"{self._msgname} {vars(self)}"


class _FrameType:
    """What decoding one message id needs, computed once from pymavlink's message class."""

    __slots__ = (
        "base", "cls", "crc_extra", "getter", "light", "lists", "names", "size", "strings",
        "unpack",
    )  # fmt: skip

    def __init__(self, cls, dialect) -> None:
        self.cls = cls
        self.crc_extra = bytes([cls.crc_extra])
        self.size = cls.unpacker.size
        self.unpack = cls.unpacker.unpack
        lengths = list(cls.lengths)
        self.names = tuple(cls.fieldnames)
        # where each field (declaration order) starts in the flat unpacked tuple (wire order)
        starts = [sum(lengths[:o]) for o in range(len(lengths))]
        first = [starts[o] for o in cls.orders]
        # one C-level pick of every field's first value; then the few fields that need more
        self.getter = itemgetter(*first) if len(first) > 1 else _one(first[0] if first else 0)
        zero = self.unpack(bytes(self.size))  # a value of each field's Python type
        lists, strings = [], []
        for name, o in zip(self.names, cls.orders, strict=True):
            if isinstance(zero[starts[o]], bytes):
                strings.append(name)  # char[N]: bytes without the NUL padding
            elif lengths[o] != 1:
                lists.append((name, starts[o], starts[o] + lengths[o]))  # arrays: lists
        self.lists = tuple(lists)
        self.strings = tuple(strings)
        attrs = {"_msgname": cls.msgname, "_msg_id": cls.id}  # field names never start with _
        self.light = type(f"Light{cls.__name__}", (LightMessage,), attrs)
        proto = cls.__new__(cls)
        dialect.MAVLink_message.__init__(proto, cls.id, cls.msgname)
        proto._fieldnames = cls.fieldnames
        proto._instance_field = cls.instance_field
        proto._instance_offset = cls.instance_offset
        self.base = dict(proto.__dict__)


class DatagramParser:
    """pymavlink's ``parse_buffer`` for whole UDP datagrams, without its byte-wise state machine.

    Unsigned MAVLink 2 frames of known message ids with a good CRC are decoded here straight from
    the datagram with the message class's own ``struct`` unpacker; the result is the same
    ``MAVLink_<name>_message`` object pymavlink's ``decode`` builds (same fields, header,
    ``_msgbuf``, ``_crc``). Anything else — MAVLink 1, signed frames, unknown ids, bad CRCs,
    garbage, truncated frames, or a signing-enabled parser — goes to pymavlink's own
    ``parse_buffer`` from that byte on, so bad data is reported exactly as before.

    UDP only: a MAVLink frame never spans datagrams. (Stream links keep ``parse_buffer``.)

    ``wanted``: optional set of message ids to decode; frames of other ids are still framed and
    CRC-checked (and counted in ``skipped``) but not decoded into message objects.
    ``light``: ids decoded as :class:`LightMessage` (fields and header ids only) instead.
    """

    def __init__(
        self,
        mav,
        wanted: frozenset[int] | set[int] | None = None,
        light: frozenset[int] | set[int] = frozenset(),
    ) -> None:
        self.mav = mav
        self.wanted = frozenset(wanted) if wanted is not None else None
        self.light = frozenset(light)
        self.skipped = 0
        # the dialect of the parser we stand in for (mavutil's, or e.g. v20 common): its message
        # classes are the ones pymavlink would build
        self._dialect = sys.modules[type(mav).__module__]
        self._types: dict[int, _FrameType | None] = {}

    def drop_partial(self) -> bool:
        """Forget bytes pymavlink buffered from a truncated frame; True if there were any.

        A MAVLink frame never spans UDP datagrams, so after a datagram whatever is left in the
        parser is the rest of a broken frame and would only delay the next good one.
        """
        mav = self.mav
        if mav.buf_len() == 0:
            return False
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = self._dialect.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
        return True

    def _type(self, msg_id: int) -> _FrameType | None:
        cls = self._dialect.mavlink_map.get(msg_id)
        t = self._types[msg_id] = _FrameType(cls, self._dialect) if cls is not None else None
        return t

    def parse(self, data: bytes) -> list:
        mav = self.mav
        if mav.signing.secret_key is not None or mav.callback is not None or mav.buf_len() > 0:
            return mav.parse_buffer(data) or []
        out = []
        types = self._types
        header = self._dialect.MAVLink_header
        new = object.__new__
        wanted = self.wanted
        light = self.light
        n = len(data)
        i = 0
        while i + _HEADER_V2 + 2 <= n and data[i] == _MAGIC_V2 and data[i + 2] == 0:
            plen = data[i + 1]
            end = i + _HEADER_V2 + 2 + plen
            if end > n:
                break
            msg_id = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
            ft = types[msg_id] if msg_id in types else self._type(msg_id)
            if ft is None:
                break
            crc = data[end - 2] | (data[end - 1] << 8)
            if crc16(data[i + 1 : end - 2] + ft.crc_extra) != crc:
                break
            if wanted is not None and msg_id not in wanted:
                self.skipped += 1
                i = end
                continue
            size = ft.size
            payload = data[i + _HEADER_V2 : end - 2]
            if plen < size:
                payload += bytes(size - plen)
            elif plen > size:
                payload = payload[:size]
            t = ft.unpack(payload)
            if msg_id in light:
                d = dict(zip(ft.names, ft.getter(t), strict=False))
                for name, start, stop in ft.lists:
                    d[name] = list(t[start:stop])
                for name in ft.strings:
                    d[name] = d[name].rstrip(b"\x00")
                d["_src_system"] = data[i + 5]
                d["_src_component"] = data[i + 6]
                m = new(ft.light)
                m.__dict__ = d
                out.append(m)
                i = end
                continue
            d = ft.base.copy()
            d.update(zip(ft.names, ft.getter(t), strict=False))  # same length by construction
            for name, start, stop in ft.lists:
                d[name] = list(t[start:stop])
            for name in ft.strings:
                d[name] = d[name].rstrip(b"\x00")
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
            mav.total_packets_received += len(out)  # as pymavlink counts: decoded messages
        if i < n:
            rest = mav.parse_buffer(data[i:] if i else data)
            if rest:
                out.extend(rest)
        return out
