"""The vehicle's MAVLink endpoint: links, telemetry streams, command/param/setpoint handling."""

from harness.mavlink.server import VehicleServer
from harness.mavlink.urls import DEFAULT_LINK_URLS, LinkUrlError, open_link, parse_url
from link_protocol.signing_keys import SigningKeyError, load_signing_key

__all__ = [
    "DEFAULT_LINK_URLS",
    "LinkUrlError",
    "SigningKeyError",
    "VehicleServer",
    "load_signing_key",
    "open_link",
    "parse_url",
]
