import math

import numpy as np
import pytest

from harness.dynamics import frames


def test_units_round_trip():
    assert frames.ft_to_m(1.0) == pytest.approx(0.3048)
    assert frames.m_to_ft(frames.ft_to_m(12.5)) == pytest.approx(12.5)
    assert frames.lbf_to_n(1.0) == pytest.approx(4.4482216)
    assert frames.n_to_lbf(frames.lbf_to_n(3.0)) == pytest.approx(3.0)


@pytest.mark.parametrize("a", [0.0, 1.0, -1.0, 3.5, -3.5, 7.0, 100.0, -100.0])
def test_wrap_angle(a):
    w = frames.wrap_angle(a)
    assert -math.pi <= w < math.pi
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-12)
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-12)


@pytest.mark.parametrize(
    "e", [(0.1, -0.2, 0.3), (0.0, 0.0, 3.0), (-1.0, 0.5, -2.5), (0.0, 0.0, 0.0)]
)
def test_quat_euler_round_trip(e):
    q = frames.euler_to_quat(*e)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert frames.quat_to_euler(q) == pytest.approx(np.array(e), abs=1e-12)


def test_rotations():
    q = frames.euler_to_quat(0.0, 0.0, math.pi / 2)  # yaw 90 deg: body x points east
    assert frames.rotate_body_to_ned(q, [1, 0, 0]) == pytest.approx([0, 1, 0], abs=1e-12)
    q = frames.euler_to_quat(0.0, math.radians(30), 0.0)  # nose up: body x climbs (-down)
    v = frames.rotate_body_to_ned(q, [1, 0, 0])
    assert v[2] == pytest.approx(-0.5)
    q = frames.euler_to_quat(0.3, -0.4, 1.2)
    v = np.array([1.0, -2.0, 0.5])
    assert frames.rotate_ned_to_body(q, frames.rotate_body_to_ned(q, v)) == pytest.approx(v)
    r = frames.quat_to_dcm(q)
    assert r @ r.T == pytest.approx(np.eye(3), abs=1e-12)


def test_quat_multiply_composes_rotations():
    a = frames.euler_to_quat(0.0, 0.0, 0.4)
    b = frames.euler_to_quat(0.0, 0.0, 0.5)
    assert frames.quat_to_euler(frames.quat_multiply(a, b))[2] == pytest.approx(0.9)


def test_ecef_to_ned_matrix_axes():
    c = frames.ecef_to_ned_matrix(0.0, 0.0)  # equator, Greenwich: ECEF x is "up"
    assert c @ np.array([1.0, 0, 0]) == pytest.approx([0, 0, -1])
    assert c @ np.array([0, 0, 1.0]) == pytest.approx([1, 0, 0])
    assert c @ np.array([0, 1.0, 0]) == pytest.approx([0, 1, 0])


def test_ground_effect_gain_formula():
    r = 0.12
    assert frames.ground_effect_gain(r, 0.2) == pytest.approx(1 / (1 - (r / 0.8) ** 2))
    assert frames.ground_effect_gain(r, 100.0) == pytest.approx(1.0, abs=1e-6)
    assert frames.ground_effect_gain(r, 0.01) == 1.25
    assert frames.ground_effect_gain(r, -1.0) == 1.25
