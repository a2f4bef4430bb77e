"""Connection URLs in MAVSDK syntax, translated to pymavlink ``mavutil`` device strings.

Accepted forms (``HOST`` may be a name or an IPv4 address):

- ``udpin://HOST:PORT``   listen on a local UDP port (default ``udpin://0.0.0.0:14540``, where PX4
  SITL and our simulated vehicle send the offboard link); replies go to whoever sent to us.
- ``udpout://HOST:PORT``  send to a remote UDP port (the vehicle listens).
- ``tcpout://HOST:PORT``  TCP client (e.g. ArduCopter SITL ``tcpout://127.0.0.1:5760``).
- ``tcpin://HOST:PORT``   TCP server, one client.
- ``serial://DEVICE[:BAUD]`` serial port, e.g. ``serial:///dev/ttyACM0:921600`` (default 57600).
- ``udp://[HOST]:PORT``   MAVSDK v1 legacy spelling of ``udpin``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

DEFAULT_URL = "udpin://0.0.0.0:14540"
DEFAULT_SERIAL_BAUD = 57600

EXPECTED_FORMS = (
    "udpin://HOST:PORT (e.g. udpin://0.0.0.0:14540), udpout://HOST:PORT, tcpout://HOST:PORT, "
    "tcpin://HOST:PORT or serial://DEVICE[:BAUD] (e.g. serial:///dev/ttyACM0:921600)"
)

_HOST_PORT = re.compile(r"^(?P<host>[A-Za-z0-9_.\-]*):(?P<port>\d+)$")
_SERIAL = re.compile(r"^(?P<device>[^:]+)(?::(?P<baud>\d+))?$")


class UrlError(ValueError):
    """A connection URL that does not match any accepted form (message names the forms)."""


@dataclass(frozen=True, slots=True)
class LinkUrl:
    """A parsed connection URL.

    ``scheme`` is one of ``udpin``, ``udpout``, ``tcpout``, ``tcpin``, ``serial``. For network
    schemes ``host``/``port`` are set; for ``serial`` ``device``/``baud``.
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
    """Parse a MAVSDK-style connection URL; raise :class:`UrlError` naming the accepted forms."""
    if not isinstance(url, str) or "://" not in url:
        raise _bad(str(url), "missing 'scheme://'")
    scheme, _, rest = url.partition("://")
    scheme = scheme.lower()
    if scheme == "udp":  # MAVSDK v1: udp://[host]:port listens
        scheme = "udpin"
    if scheme in ("udpin", "udpout", "tcpout", "tcpin"):
        m = _HOST_PORT.match(rest)
        if m is None:
            raise _bad(url, f"{scheme} needs HOST:PORT")
        host = m.group("host")
        port = int(m.group("port"))
        if not 0 < port < 65536:
            raise _bad(url, f"port {port} out of range 1..65535")
        if not host:
            if scheme in ("udpout", "tcpout"):
                raise _bad(url, f"{scheme} needs a remote HOST")
            host = "0.0.0.0"
        return LinkUrl(scheme=scheme, host=host, port=port, text=url)
    if scheme == "serial":
        m = _SERIAL.match(rest)
        if m is None or not m.group("device"):
            raise _bad(url, "serial needs DEVICE[:BAUD]")
        baud = int(m.group("baud")) if m.group("baud") else DEFAULT_SERIAL_BAUD
        if baud <= 0:
            raise _bad(url, "baud rate must be positive")
        return LinkUrl(scheme="serial", device=m.group("device"), baud=baud, text=url)
    raise _bad(url, f"unknown scheme {scheme!r}")
