"""Connection URLs in MAVSDK syntax: one parser for both ends of the link (the vehicle's
``--mavlink`` links, :mod:`harness.mavlink.urls`; ``fly --connect``, :mod:`controllers.link.urls`),
so a URL one end accepts the other reads the same way.

Accepted forms (``HOST`` a name or an IPv4 address):

- ``udpin://HOST:PORT``   listen on a local UDP port (empty HOST: ``0.0.0.0``); replies go to
  whoever sent to us. PORT 0: a free port (the listening schemes only).
- ``udpout://HOST:PORT``  send to a remote UDP port; input arriving from peers is answered.
- ``tcpin://HOST:PORT``   TCP server.
- ``tcpout://HOST:PORT``  TCP client (e.g. ArduCopter SITL ``tcpout://127.0.0.1:5760``).
- ``serial://DEVICE[:BAUD]`` serial port, e.g. ``serial:///dev/ttyACM0:921600`` (default 57600).
- ``udp://[HOST]:PORT``   MAVSDK v1's legacy spelling of ``udpin``.
- pymavlink's ``udpin:HOST:PORT`` (scheme and a single colon) for any of the schemes above.

A URL that fits none raises :class:`UrlError`, whose message names the URL, what is wrong and
every accepted form.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

DEFAULT_SERIAL_BAUD = 57600

EXPECTED_FORMS = (
    "udpin://HOST:PORT (e.g. udpin://0.0.0.0:14540), udpout://HOST:PORT, tcpout://HOST:PORT, "
    "tcpin://HOST:PORT or serial://DEVICE[:BAUD] (e.g. serial:///dev/ttyACM0:921600)"
)

_NETWORK = ("udpin", "udpout", "tcpout", "tcpin")
_LISTENING = ("udpin", "tcpin")
_HOST_PORT = re.compile(r"^(?P<host>[A-Za-z0-9_.\-]*):(?P<port>\d+)$")
_SERIAL = re.compile(r"^(?P<device>[^:]+)(?::(?P<baud>\d+))?$")


class UrlError(ValueError):
    """A connection URL that does not match any accepted form (message names the forms)."""


@dataclass(frozen=True, slots=True)
class LinkUrl:
    """A parsed connection URL.

    ``scheme`` is one of ``udpin``, ``udpout``, ``tcpout``, ``tcpin``, ``serial``. For network
    schemes ``host``/``port`` are set; for ``serial`` ``device``/``baud``. ``text``: the URL as
    given (stripped).
    """

    scheme: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0
    text: str = ""

    @property
    def mavutil_device(self) -> str:
        """The device string for ``pymavlink.mavutil.mavlink_connection``."""
        if self.scheme == "udpin":
            return f"udpin:{self.host}:{self.port}"
        if self.scheme == "udpout":
            return f"udpout:{self.host}:{self.port}"
        if self.scheme == "tcpout":
            return f"tcp:{self.host}:{self.port}"
        if self.scheme == "tcpin":
            return f"tcpin:{self.host}:{self.port}"
        return self.device

    def __str__(self) -> str:
        if self.scheme == "serial":
            return f"serial://{self.device}:{self.baud}"
        return f"{self.scheme}://{self.host}:{self.port}"


def _bad(url: str, why: str) -> UrlError:
    return UrlError(f"bad connection URL {url!r}: {why}; expected {EXPECTED_FORMS}")


def parse_url(url: str) -> LinkUrl:
    """Parse a connection URL; raise :class:`UrlError` naming the accepted forms."""
    if not isinstance(url, str):
        raise _bad(str(url), "not a string")
    text = url.strip()
    if "://" in text:
        scheme, _, rest = text.partition("://")
    elif ":" in text:  # pymavlink's spelling, udpin:HOST:PORT
        scheme, _, rest = text.partition(":")
    else:
        raise _bad(url, "missing 'scheme://'")
    scheme = scheme.lower()
    if scheme == "udp":  # MAVSDK v1: udp://[host]:port listens
        scheme = "udpin"
    if scheme in _NETWORK:
        m = _HOST_PORT.match(rest)
        if m is None:
            raise _bad(url, f"{scheme} needs HOST:PORT")
        host = m.group("host")
        port = int(m.group("port"))
        if port == 0 and scheme not in _LISTENING:
            raise _bad(url, f"port 0 (a free port) is for udpin/tcpin only, not {scheme}")
        if port > 65535:
            raise _bad(url, f"port {port} out of range 1..65535")
        if not host:
            if scheme not in _LISTENING:
                raise _bad(url, f"{scheme} needs a remote HOST")
            host = "0.0.0.0"
        return LinkUrl(scheme=scheme, host=host, port=port, text=text)
    if scheme == "serial":
        m = _SERIAL.match(rest)
        if m is None or not m.group("device"):
            raise _bad(url, "serial needs DEVICE[:BAUD]")
        baud = int(m.group("baud")) if m.group("baud") else DEFAULT_SERIAL_BAUD
        if baud <= 0:
            raise _bad(url, "baud rate must be positive")
        return LinkUrl(scheme="serial", device=m.group("device"), baud=baud, text=text)
    raise _bad(url, f"unknown scheme {scheme!r}")
