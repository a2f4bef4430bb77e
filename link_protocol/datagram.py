"""MAVLink 2 protocol code both ends of the link share: the whole-datagram decoder (pymavlink's
``parse_buffer`` without its byte-wise loop) and the message-signing state (:class:`Signing`).

Protocol-only code that depends on pymavlink and nothing else of ours, so both ends of the link
use it: the ``fly`` link layer (:mod:`controllers.link.session`) and the simulated vehicle's
endpoint (:mod:`harness.mavlink.server`). It is the one place where ``harness`` imports from
``controllers`` (see docs/architecture.md).
"""

from __future__ import annotations

import hashlib
import struct
import sys
import time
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

# ------------------------------------------------------------------ signing
#: Message ids accepted unsigned (or badly signed) when signing is on: RADIO_STATUS, which radios
#: inject without a key (the spec's example; PX4 and ArduPilot allow it too).
UNSIGNED_ALLOWED = frozenset({109})

_EPOCH_10US = 1420070400 * 100_000  # 2015-01-01 00:00 UTC, the signing epoch, in 10 us units
_NEW_STREAM_WINDOW = 6_000_000  # 1 min: how far behind us a new stream may start (spec)
_SIGN_BLOCK = struct.Struct("<BQ")  # link id, timestamp (its low 6 bytes go on the wire)
_time_ns = time.time_ns


def signing_timestamp_now() -> int:
    """The wall clock as a signing timestamp: 10 us units since 2015-01-01 00:00 UTC (0 before)."""
    t = _time_ns() // 10_000 - _EPOCH_10US
    return t if t > 0 else 0


class Signing:
    """One endpoint's MAVLink 2 signing state, shared by everything that endpoint sends and
    parses; it stands in for pymavlink's ``MAVLinkSigning`` (same attributes, see
    :meth:`install`).

    Why not pymavlink's own: it keeps one state per parser, so a vehicle with several links takes
    a packet captured on one link again on another; its ``check_signature`` stores a stream's
    timestamp before it verifies the signature, so a single forged packet stamped near 2^48
    locks the key out of that stream; and its ``sign_packet`` adds 1 per packet to a timestamp
    read from the wall clock once, which drifts from the wall clock in any long or accelerated
    run. Here:

    - outgoing timestamps are ``max(last + 1, now)`` (:meth:`next_timestamp`), monotonic and on
      the wall clock (10 us since 2015) whatever the simulation speed;
    - incoming packets are verified first, and only a verified packet moves any timestamp: its
      stream's (``(link id, system, component)``, one table for every link of the endpoint, as
      ArduPilot keeps one for all its channels) and our own (the spec's "max of received").

    ``clock``: the current timestamp (tests freeze it); ``allow_unsigned_callback`` as in
    pymavlink, ``f(mav, msg_id) -> bool`` for unsigned and failed packets.
    """

    def __init__(
        self,
        secret_key: bytes,
        link_id: int = 0,
        *,
        sign_outgoing: bool = True,
        allow_unsigned_callback=None,
        clock=signing_timestamp_now,
    ) -> None:
        if len(secret_key) != 32:
            raise ValueError("a MAVLink signing key is 32 bytes")
        self.secret_key = bytes(secret_key)
        self.link_id = link_id
        self.sign_outgoing = sign_outgoing
        self.allow_unsigned_callback = allow_unsigned_callback
        self.stream_timestamps: dict[tuple[int, int, int], int] = {}
        # pymavlink's decode() counts into these: packets with a signature block, verified ones,
        # failed ones (bad key, replayed, stale), and the unsigned/failed the callback let
        # through or rejected
        self.sig_count = self.goodsig_count = self.badsig_count = 0
        self.unsigned_count = self.reject_count = 0
        self._clock = clock
        self._next = 0  # the smallest timestamp the next outgoing packet may carry

    @property
    def timestamp(self) -> int:
        """pymavlink's field (the next outgoing timestamp), read as ``max(next, now)``: its
        ``sign_packet`` reads it and then adds 1, which gives :meth:`next_timestamp`'s rule."""
        t = self._clock()
        return t if t > self._next else self._next

    @timestamp.setter
    def timestamp(self, value: int) -> None:
        self._next = int(value)

    def next_timestamp(self) -> int:
        """The timestamp for the next signed packet: ``max(last + 1, now)``."""
        t = self._clock()
        if t < self._next:
            t = self._next
        self._next = t + 1
        return t

    def sign(self, frame: bytes) -> bytes:
        """``frame`` (header with the signed flag set, payload, CRC) plus its signature block:
        link id, 48-bit timestamp, first 6 bytes of SHA-256(key + everything before them)."""
        frame += _SIGN_BLOCK.pack(self.link_id, self.next_timestamp())[:7]
        return frame + hashlib.sha256(self.secret_key + frame).digest()[:6]

    def check_signature(self, msgbuf, src_system: int, src_component: int) -> bool:
        """pymavlink's ``MAVLink.check_signature`` (which ``decode`` calls for every signed
        frame), in the safe order: the signature first; then the stream's timestamp must grow
        (a new stream may start at most a minute behind us); only then is anything stored."""
        if hashlib.sha256(self.secret_key + msgbuf[:-6]).digest()[:6] != msgbuf[-6:]:
            return False
        ts = int.from_bytes(msgbuf[-12:-6], "little")
        stream = (msgbuf[-13], src_system, src_component)
        last = self.stream_timestamps.get(stream)
        if last is None:  # a new stream
            if ts + _NEW_STREAM_WINDOW < self.timestamp:
                return False  # more than a minute old: a stale capture
        elif ts <= last:
            return False  # replayed, or older than the stream's last packet
        self.stream_timestamps[stream] = ts
        if ts > self._next:
            self._next = ts
        return True

    def install(self, mav):
        """Make pymavlink's parser/packer ``mav`` use this state (for packing, and for every
        signed frame its ``decode`` checks, from ``parse_buffer`` or a :class:`DatagramParser`);
        several parsers may share one. Returns ``mav``."""
        mav.signing = self
        mav.check_signature = self.check_signature
        return mav


def _one(index: int):
    """``itemgetter`` for one index that still returns a tuple (as it does for several)."""

    def get(t: tuple) -> tuple:
        return (t[index],)

    return get


class LightMessage(tuple):
    """A decoded frame as our own code reads it: the fields as attributes and the accessors
    ``get_type``, ``get_msgId``, ``get_srcSystem``, ``get_srcComponent`` — not the rest of a
    pymavlink message (``_msgbuf``, ``_header``, ``to_dict`` ...), whose construction was most of
    the decoding cost. Only for the ids a :class:`DatagramParser` is asked to decode ``light``.

    Why a tuple: the message *is* the unpacked payload tuple plus the two source ids, made in
    one C call; each id's subclass reads its fields through properties on it (a dict of the
    fields per message cost ~10x more to build than the few fields a consumer reads).
    """

    __slots__ = ()
    _msgname = ""
    _msg_id = -1
    _names: tuple[str, ...] = ()

    def get_type(self) -> str:
        return self._msgname

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink's name
        return self._msg_id

    def __repr__(self) -> str:
        return f"{self._msgname} {dict((n, getattr(self, n)) for n in self._names)}"


def _light_class(cls, names, starts, orders, lengths, strings: set[str], n_values: int) -> type:
    """The :class:`LightMessage` subclass of one message class: a property per field over the
    flat unpacked tuple (arrays as lists, char[N] without the NUL padding), the source ids
    after the fields."""
    attrs: dict = {"__slots__": (), "_msgname": cls.msgname, "_msg_id": cls.id, "_names": names}
    for name, o in zip(names, orders, strict=True):
        start, length = starts[o], lengths[o]
        if name in strings:
            attrs[name] = property(lambda self, k=start: self[k].rstrip(b"\x00"))
        elif length != 1:
            attrs[name] = property(lambda self, a=start, b=start + length: list(self[a:b]))
        else:
            attrs[name] = property(itemgetter(start))
    attrs["get_srcSystem"] = lambda self, k=n_values: self[k]
    attrs["get_srcComponent"] = lambda self, k=n_values + 1: self[k]
    return type(f"Light{cls.__name__}", (LightMessage,), attrs)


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
        self.light = _light_class(
            cls, self.names, starts, cls.orders, lengths, set(strings), len(zero)
        )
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
    ``parse_buffer`` from that byte on, so bad data is reported exactly as before. With a key,
    every datagram goes there: what is accepted is then decided in one place, ``decode`` with
    the :class:`Signing` installed, as on stream links.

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
        new_tuple = tuple.__new__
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
                out.append(new_tuple(ft.light, (*t, data[i + 5], data[i + 6])))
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
