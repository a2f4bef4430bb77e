"""What both ends of the link share is written once, in link_protocol (issue 18): the URL
language, the MAVLink 2 framer, the attitude conventions and the marker layout. Each end's old
names are the shared ones, and both ends read the same input the same way."""

from __future__ import annotations

import pytest

import controllers.link.urls as fly_urls
import harness.mavlink.urls as vehicle_urls
from link_protocol import urls


def test_one_url_parser_for_both_ends():
    assert fly_urls.parse_url is vehicle_urls.parse_url is urls.parse_url
    assert fly_urls.UrlError is vehicle_urls.LinkUrlError is urls.UrlError
    assert vehicle_urls.LinkSpec is fly_urls.LinkUrl is urls.LinkUrl


@pytest.mark.parametrize(
    ("url", "parsed", "device"),
    [
        ("udpin://0.0.0.0:14540", ("udpin", "0.0.0.0", 14540), "udpin:0.0.0.0:14540"),
        ("udp://:14540", ("udpin", "0.0.0.0", 14540), "udpin:0.0.0.0:14540"),
        ("udpin:127.0.0.1:14550", ("udpin", "127.0.0.1", 14550), "udpin:127.0.0.1:14550"),
        (" tcpout://localhost:5760 ", ("tcpout", "localhost", 5760), "tcp:localhost:5760"),
        ("tcpin://:0", ("tcpin", "0.0.0.0", 0), "tcpin:0.0.0.0:0"),
        ("serial:///dev/ttyACM0", ("serial", "", 0), "/dev/ttyACM0"),
    ],
)
def test_url_forms(url, parsed, device):
    u = urls.parse_url(url)
    assert (u.scheme, u.host, u.port) == parsed
    assert u.mavutil_device == device and u.text == url.strip()
    if u.scheme == "serial":
        assert u.baud == urls.DEFAULT_SERIAL_BAUD


@pytest.mark.parametrize(
    ("url", "why"),
    [
        ("udpout://127.0.0.1:0", "port 0 (a free port) is for udpin/tcpin only"),
        ("tcpout://:5760", "tcpout needs a remote HOST"),
        ("udpin://h:65536", "port 65536 out of range 1..65535"),
        ("localhost:14540", "unknown scheme 'localhost'"),
        ("serial://:57600", "serial needs DEVICE[:BAUD]"),
    ],
)
def test_bad_url_says_why_and_the_forms(url, why):
    with pytest.raises(urls.UrlError) as ei:
        urls.parse_url(url)
    assert repr(url) in str(ei.value) and why in str(ei.value)
    assert urls.EXPECTED_FORMS in str(ei.value)


def test_one_set_of_attitude_conventions():
    import controllers.frames as fly_frames
    import harness.dynamics.frames as vehicle_frames
    from controllers.vision.estimator import r_from_quat
    from link_protocol import frames

    assert fly_frames.euler_to_quat is vehicle_frames.quat_from_euler is frames.quat_from_euler
    assert fly_frames.quat_to_euler is vehicle_frames.euler_from_quat is frames.euler_from_quat
    assert fly_frames.GRAVITY_MPS2 == vehicle_frames.STANDARD_GRAVITY_MPS2 == 9.80665
    q = frames.quat_from_euler(0.3, -0.2, 1.1)
    assert frames.euler_from_quat(*q) == pytest.approx((0.3, -0.2, 1.1), abs=1e-12)
    # the matrix both ends use, and the float rotation fly uses per tick, agree
    r = vehicle_frames.quat_to_dcm(q)
    assert (r == r_from_quat(q)).all()
    v = (1.0, -2.0, 0.5)
    assert frames.rotate_body_to_ned(q, v) == pytest.approx(tuple(r @ v), abs=1e-12)


def test_one_marker_layout_reader(tmp_path):
    import harness.sensors.camera as camera
    from controllers.vision.layout import MarkerLayout
    from link_protocol import marker_layout

    assert camera.MarkerField is marker_layout.MarkerField
    field, arrays = marker_layout.MarkerField.load(), MarkerLayout.load()
    assert [m.id for m in field.markers] == arrays.ids.tolist()
    assert (arrays.corners_m == [m.corners_m() for m in field.markers]).all()
    bad = tmp_path / "field.json"
    bad.write_text('{"dictionary": "DICT_4X4_50", "markers": [{"id": 0, "n_m": 0, "e_m": 0}]}')
    with pytest.raises(marker_layout.MarkerLayoutError, match=r"field.json: missing key 'size_m'"):
        MarkerLayout.load(bad)
    with pytest.raises(marker_layout.MarkerLayoutError, match="cannot read it"):
        marker_layout.MarkerField.load(tmp_path / "none.json")
