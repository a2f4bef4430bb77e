"""PID baseline maths: pure functions and the anti-windup, on a simple vertical plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.frames import GRAVITY_MPS2, euler_to_quat, quat_to_euler, rotate_body_to_ned
from controllers.link.estimate import Estimate
from controllers.policies.pid import (
    AltitudeGains,
    PidConfig,
    PidPolicy,
    accel_to_tilt,
    ramp,
    thrust_from_accel,
)


def est(t, alt, vz=0.0, n=0.0, e=0.0, vn=0.0, ve=0.0, yaw=0.0, ad=0.0):
    q = euler_to_quat(0.0, 0.0, yaw)
    return Estimate(
        time_s=t, time_boot_ms=int(t * 1000), pos_ned_m=np.array([n, e, -alt]),
        vel_ned_mps=np.array([vn, ve, vz]), accel_ned_mps2=np.array([0.0, 0.0, ad]),
        quat_wxyz=np.array(q),
        euler_rad=np.array([0.0, 0.0, yaw]), rates_frd_radps=np.zeros(3), agl_m=alt,
        agl_from_range=True, accel_from_imu=True, landed_state=2,
    )  # fmt: skip


def test_euler_quat_round_trip_and_rotation():
    for rpy in [(0.1, -0.2, 0.3), (-0.5, 0.4, -2.5), (0.0, 0.0, math.pi - 0.01)]:
        assert quat_to_euler(*euler_to_quat(*rpy)) == pytest.approx(rpy, abs=1e-12)
    # nose up 90 deg: body forward points up (NED -z)
    q = euler_to_quat(0.0, math.pi / 2, 0.0)
    assert rotate_body_to_ned(q, (1.0, 0.0, 0.0)) == pytest.approx((0.0, 0.0, -1.0), abs=1e-12)


def test_accel_to_tilt_signs():
    roll, pitch = accel_to_tilt(1.0, 0.0, 0.0)  # accelerate north, heading north: nose down
    assert pitch < 0 and roll == pytest.approx(0.0)
    roll, pitch = accel_to_tilt(0.0, 1.0, 0.0)  # accelerate east = right: right side down
    assert roll > 0 and pitch == pytest.approx(0.0)
    roll, pitch = accel_to_tilt(0.0, 1.0, math.pi / 2)  # heading east, accelerate east: forward
    assert pitch < 0 and roll == pytest.approx(0.0, abs=1e-12)


def test_thrust_from_accel_linear_around_hover():
    assert thrust_from_accel(0.0, 0.63, 0.40, 0.0, 0.0) == pytest.approx(0.63)
    assert thrust_from_accel(-GRAVITY_MPS2, 0.63, 0.40, 0.0, 0.0) == pytest.approx(0.40)
    tilted = thrust_from_accel(0.0, 0.63, 0.40, 0.3, 0.0)
    assert tilted > 0.63  # tilt compensation


def test_ramp():
    assert ramp(0.0, 2.0, 1.0, 0.5, 0.1) == pytest.approx(0.1)
    assert ramp(2.0, 0.0, 1.0, 0.5, 0.1) == pytest.approx(1.95)
    assert ramp(1.99, 2.0, 1.0, 0.5, 0.1) == 2.0


def test_integrator_clamped_and_frozen_when_saturated():
    pol = PidPolicy(PidConfig(alt_sp_m=2.0, thrust_max=0.7))
    pol.reset(est(0.0, 2.0))
    pol.alt_ref = 2.0
    for k in range(2000):  # stuck 1 m low forever (e.g. held down): thrust saturates at 0.7
        cmd, sig = pol.step(est(k / 36, 1.0), k / 36)
    assert cmd.thrust_norm == pytest.approx(0.7)
    assert abs(sig["alt_i"]) <= pol.cfg.altitude.i_limit_mps2 + 1e-9


def test_closed_loop_on_linear_plant_reaches_and_holds():
    """Vertical double integrator with the aircraft's thrust map and a 2-step delay."""
    hover, db = 0.66, 0.40  # true hover differs from the feed-forward 0.63: the I term trims it
    pol = PidPolicy(PidConfig(alt_sp_m=2.0))
    z, vz, dt = 0.0, 0.0, 1 / 36
    pol.reset(est(0.0, 0.0))
    pipe = [0.0, 0.0]
    alts = []
    a = 0.0  # the IMU's vertical acceleration (up), as HIGHRES_IMU gives it
    for k in range(36 * 40):
        t = k * dt
        cmd, _ = pol.step(est(t, z, vz=-vz, ad=-a), t)
        pipe.append(cmd.thrust_norm)
        th = pipe.pop(0)
        a = GRAVITY_MPS2 * max(0.0, th - db) / (hover - db) - GRAVITY_MPS2
        vz += a * dt
        z = max(0.0, z + vz * dt)
        if z == 0.0:
            vz = max(0.0, vz)
        alts.append(z)
    tail = np.array(alts[36 * 15 :])
    assert np.sqrt(np.mean((tail - 2.0) ** 2)) < 0.01
    assert max(alts) < 2.3  # bounded overshoot


def test_biased_autopilot_velocity_does_not_offset_the_height():
    """The autopilot's vertical velocity 0.15 m/s off (PX4 SIH's baro-driven EKF is off by that
    much for seconds) while the rangefinder is right: the climb rate comes from the range and
    the IMU, so the hold stays on 2 m (with the raw velocity in the D term it sat kd/kp x 0.15
    = 0.12 m off)."""
    hover, db = 0.63, 0.40
    pol = PidPolicy(PidConfig(alt_sp_m=2.0, altitude=AltitudeGains(ki=0.0)))  # no I: P+D only
    z, vz, dt, a = 0.0, 0.0, 1 / 36, 0.0
    pol.reset(est(0.0, 0.0))
    alts = []
    for k in range(36 * 30):
        t = k * dt
        cmd, _ = pol.step(est(t, z, vz=-vz + 0.15, ad=-a), t)
        a = GRAVITY_MPS2 * max(0.0, cmd.thrust_norm - db) / (hover - db) - GRAVITY_MPS2
        if z == 0.0 and a < 0.0:
            a = 0.0  # resting on the ground
        vz += a * dt
        z = max(0.0, z + vz * dt)
        alts.append(z)
    tail = np.array(alts[36 * 15 :])
    assert abs(float(np.mean(tail)) - 2.0) < 0.02
