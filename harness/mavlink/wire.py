"""The vehicle's MAVLink 2 wire: the framer its telemetry goes out with and the test its UDP links
tell MAVLink peers from junk senders by.

The framer (:class:`Framer`, :class:`MessageType`, :func:`message_type`) is
:mod:`link_protocol.framing`, shared with ``fly``'s setpoint framer; the CRC, signing and
datagram decoder are :mod:`link_protocol.datagram`'s. Their names are re-exported here.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

# One CRC, one framer, one datagram decoder and one signing state for both ends of the link
# (link_protocol, shared with the controller; see docs/architecture.md).
from link_protocol.datagram import Signing, signing_timestamp_now  # noqa: F401 - re-export
from link_protocol.datagram import crc16 as _crc
from link_protocol.framing import Framer, MessageType, message_type  # noqa: F401 - re-export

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
