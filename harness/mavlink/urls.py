"""The vehicle's ``--mavlink`` links from connection URLs in MAVSDK syntax.

The URL language is :mod:`link_protocol.urls`, one parser for both ends of the link; this module
keeps its old names (``LinkSpec``, ``LinkUrlError``) for it and adds what is the vehicle's own:
PX4 SITL's default links and :func:`open_link`.
"""

from __future__ import annotations

import errno

from harness.mavlink.links import (
    Link,
    SerialLink,
    TcpInLink,
    TcpOutLink,
    UdpInLink,
    UdpOutLink,
)
from link_protocol.urls import LinkUrl, UrlError, parse_url

__all__ = ["DEFAULT_LINK_URLS", "LinkSpec", "LinkUrlError", "open_link", "parse_url"]

#: PX4 SITL instance 0: offboard API port and ground-station port.
DEFAULT_LINK_URLS: tuple[str, ...] = ("udpout://127.0.0.1:14540", "udpout://127.0.0.1:14550")

#: the names this module had before the parser moved to link_protocol
LinkSpec = LinkUrl
LinkUrlError = UrlError


def open_link(url: str | LinkUrl) -> Link:
    """The link ``url`` describes, opened; an OSError names the URL (and a port in use)."""
    spec = parse_url(url) if isinstance(url, str) else url
    try:
        return _open(spec)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            why = (
                f"port {spec.port} is in use (another vehicle, e.g. one started with the same "
                "--instance, or another program has it); pick another port or --instance"
            )
        else:
            why = exc.strerror or str(exc)
        raise OSError(exc.errno, f"{spec}: {why}") from None


def _open(spec: LinkUrl) -> Link:
    if spec.scheme == "udpin":
        return UdpInLink(spec.host, spec.port, spec.text)
    if spec.scheme == "udpout":
        return UdpOutLink(spec.host, spec.port, spec.text)
    if spec.scheme == "tcpin":
        return TcpInLink(spec.host, spec.port, spec.text)
    if spec.scheme == "tcpout":
        return TcpOutLink(spec.host, spec.port, spec.text)
    return SerialLink(spec.device, spec.baud, spec.text)
