"""Open a pymavlink connection from a MAVSDK-style URL, MAVLink 2, optionally signed.

pymavlink chooses the wire protocol from the ``MAVLINK20`` environment variable when ``mavutil``
is first imported, so this module sets it before importing: signing needs MAVLink 2.
"""

from __future__ import annotations

import os
from operator import itemgetter

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from .urls import LinkUrl, parse_url

mavlink = mavutil.mavlink

#: Our identity on the link: MAVLink system 255 is the conventional GCS/companion id outside the
#: vehicle's own system; component 191 = MAV_COMP_ID_ONBOARD_COMPUTER.
DEFAULT_SOURCE_SYSTEM = 255
DEFAULT_SOURCE_COMPONENT = 191


class LinkOpenError(RuntimeError):
    """The transport could not be opened (port in use, no such device, connection refused)."""


def _accept_unsigned(_mav, _msg_id) -> bool:
    # Outgoing traffic is signed (authenticates our commands to the vehicle). Incoming telemetry is
    # accepted signed (verified) or unsigned, because many autopilots only check, never sign.
    return True


def open_connection(
    url: str | LinkUrl,
    source_system: int = DEFAULT_SOURCE_SYSTEM,
    source_component: int = DEFAULT_SOURCE_COMPONENT,
    signing_key: bytes | None = None,
    signing_link_id: int = 0,
):
    """Open the link; return the ``mavutil`` connection object (non-blocking reads).

    With ``signing_key`` every outgoing message is signed (MAVLink 2 signing, timestamps from the
    wall clock as the signing spec requires); incoming messages are verified when signed.
    """
    link = url if isinstance(url, LinkUrl) else parse_url(url)
    kwargs = {"source_system": source_system, "source_component": source_component}
    if link.scheme == "serial":
        try:
            import serial  # noqa: F401
        except ImportError:
            msg = f"{link}: serial links need pyserial (pip install pyserial)"
            raise LinkOpenError(msg) from None
        kwargs["baud"] = link.baud
    if link.scheme == "tcpout":
        kwargs["retries"] = 1
    try:
        conn = mavutil.mavlink_connection(link.mavutil_device, autoreconnect=False, **kwargs)
    except OSError as exc:
        raise LinkOpenError(f"{link}: cannot open ({exc.strerror or exc})") from None
    except Exception as exc:  # pymavlink raises bare exceptions for refused TCP, bad serial ...
        raise LinkOpenError(f"{link}: cannot open ({exc})") from None
    if conn.WIRE_PROTOCOL_VERSION != "2.0":
        raise LinkOpenError(
            "pymavlink was imported in MAVLink 1 mode before controllers.link; set MAVLINK20=1"
        )
    conn.robust_parsing = True
    conn.mav.robust_parsing = True
    if signing_key is not None:
        conn.setup_signing(
            signing_key,
            sign_outgoing=True,
            allow_unsigned_callback=_accept_unsigned,
            link_id=signing_link_id,
        )
    return conn


# ---------------------------------------------------------------- fast receive path
try:  # pymavlink's own CRC uses fastcrc when installed; call the raw function
    import fastcrc as _fastcrc

    _mcrf4xx = _fastcrc.crc16.mcrf4xx

    def _crc16(buf: bytes) -> int:
        return _mcrf4xx(buf, 0xFFFF)

except Exception:  # pragma: no cover - without fastcrc

    def _crc16(buf: bytes) -> int:
        return mavlink.x25crc(buf).crc


_MAGIC_V2 = 0xFD
_HEADER_V2 = 10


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
    """

    def __init__(self, mav, wanted: frozenset[int] | set[int] | None = None) -> None:
        self.mav = mav
        self.wanted = frozenset(wanted) if wanted is not None else None
        self.skipped = 0
        self._types: dict[int, _FrameType | None] = {}

    def _type(self, msg_id: int) -> _FrameType | None:
        cls = mavlink.mavlink_map.get(msg_id)
        t = self._types[msg_id] = _FrameType(cls) if cls is not None else None
        return t

    def parse(self, data: bytes) -> list:
        mav = self.mav
        if mav.signing.secret_key is not None or mav.callback is not None or mav.buf_len() > 0:
            return mav.parse_buffer(data) or []
        out = []
        types = self._types
        header = mavlink.MAVLink_header
        new = object.__new__
        wanted = self.wanted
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
            if _crc16(data[i + 1 : end - 2] + ft.crc_extra) != crc:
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
            mav.total_packets_received += len(out)  # as pymavlink counts: decoded messages
        if i < n:
            rest = mav.parse_buffer(data[i:] if i else data)
            if rest:
                out.extend(rest)
        return out


class SetpointFramer:
    """SET_ATTITUDE_TARGET framed straight from its fields: the bytes, sequence numbers and
    counters of pymavlink's ``set_attitude_target_send`` without building a message object
    (~3x cheaper). Signed links and links with a send callback use pymavlink itself.
    """

    def __init__(self, conn) -> None:
        self.conn = conn
        cls = mavlink.MAVLink_set_attitude_target_message
        self._pack = cls.unpacker.pack
        n_values = len(cls.unpacker.unpack(bytes(cls.unpacker.size)))
        self._pad = (0.0,) * (n_values - 12)  # extension fields this dialect has (thrust_body)
        self._tail = bytes([cls.crc_extra])
        self._id_bytes = bytes((cls.id & 0xFF, (cls.id >> 8) & 0xFF, cls.id >> 16))
        self._v2 = mavlink.WIRE_PROTOCOL_VERSION == "2.0"

    def send(
        self,
        time_boot_ms: int,
        target_system: int,
        target_component: int,
        type_mask: int,
        q,
        body_roll_rate: float,
        body_pitch_rate: float,
        body_yaw_rate: float,
        thrust: float,
    ) -> None:
        conn = self.conn
        mav = conn.mav
        if mav.signing.sign_outgoing or mav.send_callback is not None or not self._v2:
            mav.set_attitude_target_send(
                time_boot_ms, target_system, target_component, type_mask, q, body_roll_rate,
                body_pitch_rate, body_yaw_rate, thrust,
            )  # fmt: skip
            return
        payload = (
            self._pack(
                time_boot_ms,
                q[0],
                q[1],
                q[2],
                q[3],
                body_roll_rate,
                body_pitch_rate,
                body_yaw_rate,
                thrust,
                target_system,
                target_component,
                type_mask,
                *self._pad,
            ).rstrip(b"\x00")
            or b"\x00"
        )  # fmt: skip  (MAVLink 2 payload truncation, >= 1 byte)
        body = (
            bytes((0xFD, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent))
            + self._id_bytes
            + payload
        )
        crc = _crc16(body[1:] + self._tail)
        buf = body + bytes((crc & 0xFF, crc >> 8))
        conn.write(buf)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)
