"""``fly --connect``: connection URLs in MAVSDK syntax, translated to pymavlink ``mavutil``
device strings (:attr:`LinkUrl.mavutil_device`).

The URL language is :mod:`link_protocol.urls`, one parser for both ends of the link (its names are
re-exported here); what is fly's own is the default, ``udpin://0.0.0.0:14540``, where PX4 SITL
and our simulated vehicle send the offboard link.
"""

from __future__ import annotations

from link_protocol.urls import DEFAULT_SERIAL_BAUD, EXPECTED_FORMS, LinkUrl, UrlError, parse_url

__all__ = [
    "DEFAULT_SERIAL_BAUD",
    "DEFAULT_URL",
    "EXPECTED_FORMS",
    "LinkUrl",
    "UrlError",
    "parse_url",
]

DEFAULT_URL = "udpin://0.0.0.0:14540"
