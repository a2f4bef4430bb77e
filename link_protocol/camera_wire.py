"""The simulator's camera frames on the wire (``sitl`` sends them, ``fly --camera sim:...``
reads them); see :mod:`harness.camera_stream` for the timing rules.

Wire format (one frame = one or more UDP datagrams, little endian)::

    datagram := header payload_chunk
    header   := "SMPF" u8 version(=1) u8 kind(0 frame, 1 drop notice) u16 reserved
                u32 seq u16 chunk_index u16 chunk_count                     (16 bytes)
    message  := concatenation of the chunks of one seq, in index order
              = u32 meta_len, meta (UTF-8 JSON), image bytes

``meta``: ``seq``, ``capture_s`` / ``capture_ms``, ``deliver_s`` / ``deliver_ms``,
``next_deliver_ms``, ``encoding`` (raw: height x width uint8 row-major | jpeg | png), ``width``,
``height``, ``camera`` (``K`` = fx, fy, cx, cy; ``dist``; ``R_body_cam`` row-major; mount offset),
``layout`` (file name of the marker field), and ``truth`` (if ``truth_in_stream``): the true CG
position in the marker frame ``pos_m``, ``agl_m``, ``quat_wxyz``, ``vel_ned_mps`` at capture.
``_ms`` values use the telemetry's rounding (``int(t * 1000 + 0.5)``).
"""

from __future__ import annotations

import json
import math
import struct

MAGIC = b"SMPF"
VERSION = 1
KIND_FRAME, KIND_DROP = 0, 1
HEADER = struct.Struct("<4sBBHIHH")
MAX_CHUNK = 60000
_META_LEN = struct.Struct("<I")


def to_ms(t_s: float) -> int:
    return int(t_s * 1000.0 + 0.5)


def pack_message(kind: int, seq: int, meta: dict, image: bytes = b"") -> list[bytes]:
    """Datagrams of one message (see the module docstring)."""
    meta_b = json.dumps(meta, separators=(",", ":")).encode()
    body = _META_LEN.pack(len(meta_b)) + meta_b + image
    n = max(1, math.ceil(len(body) / MAX_CHUNK))
    return [
        HEADER.pack(MAGIC, VERSION, kind, 0, seq & 0xFFFFFFFF, i, n)
        + body[i * MAX_CHUNK : (i + 1) * MAX_CHUNK]
        for i in range(n)
    ]


def unpack_body(body: bytes) -> tuple[dict, bytes]:
    """A reassembled message -> (meta, image bytes)."""
    (meta_len,) = _META_LEN.unpack_from(body)
    return json.loads(body[4 : 4 + meta_len]), body[4 + meta_len :]
