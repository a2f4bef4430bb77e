"""Hostile but well-formed MAVLink 2 packets: correct framing and CRC, hostile field values.

Every packet is a valid MAVLink 2 frame of a message of the ardupilotmega dialect (which includes
common), so it passes a receiver's framing and CRC checks and reaches its message handlers. The
field values are what a confused or malicious peer sends: NaN, +-Inf, huge and negative numbers,
the limits of each integer type, out-of-range enum values, random bits, strings without a NUL or
with bytes that are not ASCII. Some values are plausible on purpose (valid enum entries, small
integers, real parameter names, the vehicle's own system id as target) so that the packets get
past the first checks into the code behind them.

All randomness comes from the ``numpy.random.Generator`` given to :class:`HostilePackets`: the
same seed gives the same packets, byte for byte.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Sequence

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as dialect

from link_protocol.datagram import crc16

#: every message of the common and ardupilotmega dialects (ardupilotmega includes common)
ALL_MESSAGE_IDS: tuple[int, ...] = tuple(sorted(dialect.mavlink_map))

_F32 = struct.Struct("<f")
_F64 = struct.Struct("<d")
_INT_FORMATS = {
    "uint8_t": ("<B", 0, 2**8 - 1),
    "int8_t": ("<b", -(2**7), 2**7 - 1),
    "uint16_t": ("<H", 0, 2**16 - 1),
    "int16_t": ("<h", -(2**15), 2**15 - 1),
    "uint32_t": ("<I", 0, 2**32 - 1),
    "int32_t": ("<i", -(2**31), 2**31 - 1),
    "uint64_t": ("<Q", 0, 2**64 - 1),
    "int64_t": ("<q", -(2**63), 2**63 - 1),
}
_INT_STRUCTS = {t: (struct.Struct(f), lo, hi) for t, (f, lo, hi) in _INT_FORMATS.items()}

#: float values that break naive code: not finite, huge, tiny, signed zero, the edges of the
#: integer types a float is often cast to, and numbers that are ids elsewhere (70000 > uint16)
HOSTILE_FLOATS: tuple[float, ...] = (
    math.nan, -math.nan, math.inf, -math.inf,
    1e30, -1e30, 3.4028234e38, -3.4028234e38, 1e-45, -1e-45, 0.0, -0.0,
    -1.0, 1.0, 0.5, -0.5, 2.0**31, -(2.0**31), 2.0**32, 2.0**63, 2.0**64, 4.2e9,
    70000.0, -70000.0, 65535.0, 65536.0, 16777217.0, 21196.0, -21196.0, 1e10,
)  # fmt: skip
_TARGET_FIELDS = frozenset({"target_system", "target", "target_component"})
_MAGIC_V2 = 0xFD


class HostilePackets:
    """A seeded source of valid-CRC MAVLink 2 packets with hostile field values.

    ``focus_ids``: message ids drawn half of the time (the ones the receiver handles, so that
    its handlers see most of the traffic); the other half is drawn from every message of the
    dialects. ``focus_values``: per field name, plausible values drawn a third of the time
    (e.g. the commands or parameter names the receiver implements). ``target``: the receiver's
    (system, component), used as the target of most addressed packets.
    """

    def __init__(
        self,
        rng: np.random.Generator,
        focus_ids: Iterable[int] = (),
        focus_values: dict[str, Sequence] | None = None,
        source: tuple[int, int] = (255, 190),
        target: tuple[int, int] = (1, 1),
        message_ids: Sequence[int] = ALL_MESSAGE_IDS,
    ) -> None:
        self.rng = rng
        self.message_ids = tuple(message_ids)
        self.focus_ids = tuple(m for m in focus_ids if m in dialect.mavlink_map)
        self.focus_values = {k: tuple(v) for k, v in (focus_values or {}).items()}
        self.source = source
        self.target = target
        self._seq = 0
        self._layouts: dict[int, tuple] = {}
        self._enum_values: dict[tuple[str, str], tuple[int, ...]] = {}

    # -- values -------------------------------------------------------------------------------
    def _float_bytes(self, packer: struct.Struct, bits: int) -> bytes:
        rng = self.rng
        u = rng.random()
        if u < 0.45:
            v = HOSTILE_FLOATS[rng.integers(len(HOSTILE_FLOATS))]
        elif u < 0.75:
            v = float(rng.integers(-5, 600))  # ids, enum values, modes, counts
        elif u < 0.9:
            return rng.bytes(bits // 8)  # any bit pattern: NaN payloads, denormals
        else:
            v = float(rng.normal() * 10.0 ** rng.integers(0, 12))
        try:
            return packer.pack(v)
        except OverflowError:  # beyond float32: the largest finite one
            return packer.pack(math.copysign(3.4028234e38, v))

    def _int_value(self, ftype: str, enum: str | None) -> int:
        rng = self.rng
        _, lo, hi = _INT_STRUCTS[ftype]
        u = rng.random()
        if enum is not None and u < 0.4:
            entries = self._enum_values.get((enum, ftype))
            if entries is None:
                values = (k for k in dialect.enums.get(enum, {}) if lo <= k <= hi)
                entries = self._enum_values[(enum, ftype)] = tuple(values)
            if entries:
                return int(entries[rng.integers(len(entries))])
        if u < 0.7:
            edges = (lo, hi, 0, 1, hi - 1, lo + 1, -1 if lo < 0 else hi // 2 + 1)
            return int(edges[rng.integers(len(edges))])
        if u < 0.85:
            return int(rng.integers(0, 600)) if hi >= 600 else int(rng.integers(lo, hi + 1))
        return int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64 if lo == 0 else np.int64))

    def _text_bytes(self, n: int, name: str) -> bytes:
        rng = self.rng
        u = rng.random()
        focus = self.focus_values.get(name)
        if focus and u < 0.5:
            raw = str(focus[rng.integers(len(focus))]).encode("ascii", "replace")
            return raw[:n].ljust(n, b"\0")
        if u < 0.75:
            return rng.bytes(n)  # no NUL, not ASCII
        k = int(rng.integers(0, n + 1))
        printable = rng.integers(32, 127, size=k, dtype=np.uint8).tobytes()
        return printable.ljust(n, b"\0")

    def _field_bytes(self, name: str, ftype: str, count: int, enum: str | None) -> bytes:
        rng = self.rng
        if ftype == "char":
            return self._text_bytes(count, name)
        if name in _TARGET_FIELDS and count == 1:
            own = self.target[0] if name != "target_component" else self.target[1]
            u = rng.random()
            v = own if u < 0.75 else 0 if u < 0.9 else int(rng.integers(0, 256))
            return bytes([v])
        out = []
        focus = self.focus_values.get(name)
        for _ in range(count):
            if focus and rng.random() < 1 / 3:
                v = focus[rng.integers(len(focus))]
                if ftype in ("float", "double"):
                    out.append((_F32 if ftype == "float" else _F64).pack(float(v)))
                else:
                    packer, lo, hi = _INT_STRUCTS[ftype]
                    out.append(packer.pack(min(max(int(v), lo), hi)))
            elif ftype == "float":
                out.append(self._float_bytes(_F32, 32))
            elif ftype == "double":
                out.append(self._float_bytes(_F64, 64))
            else:
                packer = _INT_STRUCTS[ftype][0]
                out.append(packer.pack(self._int_value(ftype, enum)))
        return b"".join(out)

    # -- packets ------------------------------------------------------------------------------
    def _layout(self, msg_id: int) -> tuple:
        lay = self._layouts.get(msg_id)
        if lay is None:
            cls = dialect.mavlink_map[msg_id]
            decl = {n: i for i, n in enumerate(cls.fieldnames)}
            fields = []
            # fieldtypes are in declaration order, array_lengths in wire order
            for w, name in enumerate(cls.ordered_fieldnames):
                enum = cls.fieldenums_by_name.get(name)
                count = max(1, cls.array_lengths[w])
                fields.append((name, cls.fieldtypes[decl[name]], count, enum))
            lay = self._layouts[msg_id] = (bytes([cls.crc_extra]), tuple(fields))
        return lay

    def next_message_id(self) -> int:
        rng = self.rng
        if self.focus_ids and rng.random() < 0.5:
            return self.focus_ids[rng.integers(len(self.focus_ids))]
        return self.message_ids[rng.integers(len(self.message_ids))]

    def payload(self, msg_id: int) -> bytes:
        _, fields = self._layout(msg_id)
        return b"".join(self._field_bytes(n, t, c, e) for n, t, c, e in fields)

    def packet(self, msg_id: int | None = None) -> tuple[int, bytes]:
        """(message id, one MAVLink 2 frame with a correct CRC)."""
        rng = self.rng
        if msg_id is None:
            msg_id = self.next_message_id()
        crc_extra, _ = self._layout(msg_id)
        payload = self.payload(msg_id)
        # MAVLink 2 drops trailing zero bytes (at least one byte stays); now and then cut more:
        # a receiver fills the missing end with zeros (that is how extension fields arrive)
        payload = payload.rstrip(b"\0") or b"\0"
        if rng.random() < 0.05:
            payload = payload[: int(rng.integers(1, len(payload) + 1))]
        src_sys, src_comp = self.source
        if rng.random() < 0.05:
            src_sys, src_comp = int(rng.integers(0, 256)), int(rng.integers(0, 256))
        self._seq = (self._seq + 1) & 0xFF
        header = bytes(
            (
                len(payload), 0, 0, self._seq, src_sys, src_comp,
                msg_id & 0xFF, (msg_id >> 8) & 0xFF, msg_id >> 16,
            )
        )  # fmt: skip
        body = header + payload
        crc = crc16(body + crc_extra)
        return msg_id, bytes((_MAGIC_V2,)) + body + struct.pack("<H", crc)
