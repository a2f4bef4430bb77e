"""Open a pymavlink connection from a MAVSDK-style URL, MAVLink 2, optionally signed.

pymavlink chooses the wire protocol from the ``MAVLINK20`` environment variable when ``mavutil``
is first imported, so this module sets it before importing: signing needs MAVLink 2.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from link_protocol.datagram import UNSIGNED_ALLOWED, Signing
from link_protocol.framing import MessageType, frame_v2

from .urls import LinkUrl, parse_url

mavlink = mavutil.mavlink

#: Our identity on the link: MAVLink system 255 is the conventional GCS/companion id outside the
#: vehicle's own system; component 191 = MAV_COMP_ID_ONBOARD_COMPUTER.
DEFAULT_SOURCE_SYSTEM = 255
DEFAULT_SOURCE_COMPONENT = 191


class LinkOpenError(RuntimeError):
    """The transport could not be opened (port in use, no such device, connection refused)."""


def _allow_unsigned(_mav, msg_id: int) -> bool:
    """With a key, what may come in unsigned or badly signed: RADIO_STATUS only (the spec's
    exception). Anything else is refused by pymavlink's decode (a BAD_DATA) and counted in
    ``signing.reject_count``: a spoofed HEARTBEAT (POWEROFF, disarmed, another mode) or state
    message must not steer the session. An autopilot that does not sign needs no key here."""
    return msg_id in UNSIGNED_ALLOWED


def open_connection(
    url: str | LinkUrl,
    source_system: int = DEFAULT_SOURCE_SYSTEM,
    source_component: int = DEFAULT_SOURCE_COMPONENT,
    signing_key: bytes | None = None,
    signing_link_id: int = 0,
    transport=None,
):
    """Open the link; return the ``mavutil`` connection object (non-blocking reads).

    ``transport``: an object whose ``open(source_system, source_component)`` returns the
    connection instead of opening ``url`` (the in-process link, :mod:`.memory`); it is set up
    like a socket's (robust parsing, signing).

    With ``signing_key`` every outgoing message is signed (MAVLink 2 signing, timestamps from the
    wall clock as the signing spec requires) and only verified incoming messages are accepted
    (plus RADIO_STATUS): ``conn.mav.signing`` is a :class:`~link_protocol.datagram.Signing`.
    """
    link = url if isinstance(url, LinkUrl) else parse_url(url)
    kwargs = {"source_system": source_system, "source_component": source_component}
    if transport is not None:
        conn = transport.open(source_system, source_component)
    else:
        conn = _open_url(link, kwargs)
    if conn.WIRE_PROTOCOL_VERSION != "2.0":
        raise LinkOpenError(
            "pymavlink was imported in MAVLink 1 mode before controllers.link; set MAVLINK20=1"
        )
    conn.robust_parsing = True
    conn.mav.robust_parsing = True
    if signing_key is not None:
        Signing(signing_key, signing_link_id, allow_unsigned_callback=_allow_unsigned).install(
            conn.mav
        )
    return conn


def _open_url(link: LinkUrl, kwargs: dict):
    """The ``mavutil`` connection of a parsed URL (:class:`LinkOpenError` if it cannot open)."""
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
    return conn


class SetpointFramer:
    """SET_ATTITUDE_TARGET framed straight from its fields by
    :func:`link_protocol.framing.frame_v2` (the vehicle's framer too): the bytes, sequence numbers
    and counters of pymavlink's ``set_attitude_target_send`` without building a message object
    (~3x cheaper). Signed with the link's :class:`~link_protocol.datagram.Signing` (what
    :func:`open_connection` installs: timestamps ``max(last + 1, now)``) when it has one; links
    signed otherwise or with a send callback use pymavlink itself.
    """

    def __init__(self, conn) -> None:
        self.conn = conn
        cls = mavlink.MAVLink_set_attitude_target_message
        self._mtype = MessageType(cls)
        self._pack = cls.unpacker.pack
        n_values = len(cls.unpacker.unpack(bytes(cls.unpacker.size)))
        self._pad = (0.0,) * (n_values - 12)  # extension fields this dialect has (thrust_body)
        self._v2 = mavlink.WIRE_PROTOCOL_VERSION == "2.0"
        # udpin (``fly``'s lockstep link): pymavlink's mavudp.write reads the clock and builds a
        # set per datagram to expire idle clients; with one client it always sends to it, so
        # :meth:`_write` does that sendto directly (same bytes, same address)
        self._udp_server = isinstance(conn, mavutil.mavudp) and bool(conn.udp_server)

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
        signing = mav.signing
        signed = signing.sign_outgoing
        if (
            (signed and not isinstance(signing, Signing))
            or mav.send_callback is not None
            or not self._v2
        ):
            mav.set_attitude_target_send(
                time_boot_ms, target_system, target_component, type_mask, q, body_roll_rate,
                body_pitch_rate, body_yaw_rate, thrust,
            )  # fmt: skip
            return
        payload = self._pack(
            time_boot_ms, q[0], q[1], q[2], q[3], body_roll_rate, body_pitch_rate,
            body_yaw_rate, thrust, target_system, target_component, type_mask, *self._pad,
        )  # fmt: skip
        buf = frame_v2(
            self._mtype, payload, mav.seq, mav.srcSystem, mav.srcComponent,
            signing if signed else None,
        )  # fmt: skip
        self._write(conn, buf)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)

    def _write(self, conn, buf: bytes) -> None:
        """``conn.write(buf)``; for a udpin link with exactly one client, its ``sendto`` alone.

        mavudp.write with one client sends to it whatever its idle time, and swallows socket
        errors; anything else (several clients, none, other link types) goes through pymavlink.
        """
        if self._udp_server:
            clients = conn.clients
            if len(clients) == 1:
                for address in clients:
                    try:  # noqa: SIM105 - contextlib.suppress costs more than the rest
                        conn.port.sendto(buf, address)
                    except OSError:  # mavudp.write: ``except socket.error: pass``
                        pass
                return
        conn.write(buf)
