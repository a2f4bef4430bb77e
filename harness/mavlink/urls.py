"""MAVSDK-style connection URLs -> links.

Accepted forms (MAVSDK syntax, plus the ``udp://`` legacy alias and pymavlink-style ``udpin:h:p``):

- ``udpin://host:port``   listen on host:port (``0.0.0.0`` for all interfaces), answer senders
- ``udpout://host:port``  send to host:port, accept and answer input arriving from peers
- ``udp://host:port``     same as ``udpin`` (MAVSDK's old spelling)
- ``tcpin://host:port``   TCP server
- ``tcpout://host:port``  TCP client
- ``serial:///dev/ttyUSB0:57600``  serial device and baud (default 57600)
"""

from __future__ import annotations

from dataclasses import dataclass

from harness.mavlink.links import (
    Link,
    SerialLink,
    TcpInLink,
    TcpOutLink,
    UdpInLink,
    UdpOutLink,
)

#: PX4 SITL instance 0: offboard API port and ground-station port.
DEFAULT_LINK_URLS: tuple[str, ...] = ("udpout://127.0.0.1:14540", "udpout://127.0.0.1:14550")

_SCHEMES = ("udpin", "udpout", "udp", "tcpin", "tcpout", "serial")


class LinkUrlError(ValueError):
    pass


@dataclass(frozen=True, slots=True)
class LinkSpec:
    scheme: str  # udpin, udpout, tcpin, tcpout, serial
    host: str = ""
    port: int = 0
    path: str = ""
    baud: int = 0
    url: str = ""


def parse_url(url: str) -> LinkSpec:
    raw = url.strip()
    if "://" in raw:
        scheme, rest = raw.split("://", 1)
    elif ":" in raw:
        scheme, rest = raw.split(":", 1)
    else:
        raise LinkUrlError(f"{url!r}: expected scheme://..., one of {', '.join(_SCHEMES)}")
    scheme = scheme.lower()
    if scheme not in _SCHEMES:
        raise LinkUrlError(f"{url!r}: unknown scheme {scheme!r} (use {', '.join(_SCHEMES)})")
    if scheme == "udp":
        scheme = "udpin"
    if scheme == "serial":
        path, baud = rest, 57600
        if ":" in rest:
            path, b = rest.rsplit(":", 1)
            try:
                baud = int(b)
            except ValueError:
                raise LinkUrlError(f"{url!r}: baud rate {b!r} is not a number") from None
        if not path:
            raise LinkUrlError(f"{url!r}: missing serial device path")
        return LinkSpec("serial", path=path, baud=baud, url=raw)
    if ":" not in rest:
        raise LinkUrlError(f"{url!r}: expected host:port")
    host, p = rest.rsplit(":", 1)
    host = host.strip("[]") or ("0.0.0.0" if scheme in ("udpin", "tcpin") else "127.0.0.1")
    try:
        port = int(p)
    except ValueError:
        raise LinkUrlError(f"{url!r}: port {p!r} is not a number") from None
    if not 0 <= port <= 65535 or (port == 0 and scheme not in ("udpin", "tcpin")):
        raise LinkUrlError(f"{url!r}: port {port} out of range")
    return LinkSpec(scheme, host=host, port=port, url=raw)


def open_link(url: str | LinkSpec) -> Link:
    spec = parse_url(url) if isinstance(url, str) else url
    if spec.scheme == "udpin":
        return UdpInLink(spec.host, spec.port, spec.url)
    if spec.scheme == "udpout":
        return UdpOutLink(spec.host, spec.port, spec.url)
    if spec.scheme == "tcpin":
        return TcpInLink(spec.host, spec.port, spec.url)
    if spec.scheme == "tcpout":
        return TcpOutLink(spec.host, spec.port, spec.url)
    return SerialLink(spec.path, spec.baud, spec.url)
