"""Physics of the smp_quad model through QuadrotorFdm (real JSBSim, no mocks).

The numbers checked here are the ones documented in aircraft/README.md.
"""

import math

import numpy as np
import pytest

from harness.dynamics.crash import CrashDetector
from harness.dynamics.fdm import REST_AGL_M, ROTOR_ABOVE_CG_M, ROTOR_RADIUS_M, QuadrotorFdm
from harness.dynamics.frames import M_TO_FT
from harness.dynamics.state import AttitudeMode, InnerLoopCommand

DEADBAND = 0.40
HOVER_BAND = (0.60, 0.66)  # documented hover thrust_norm out of ground effect (measured 0.627)
LIFTOFF = 0.6116  # documented lift-off thrust_norm in ground effect


def _cmd(thrust, **kw):
    return InnerLoopCommand(thrust_norm=thrust, **kw)


def _hold_altitude(f, alt_m, seconds, base=0.63):
    """Simple altitude PI(D) loop at 36 Hz; returns the mean thrust of the last second."""
    integ, hist = 0.0, []
    for _ in range(int(seconds * 36)):
        s = f.state()
        e = -alt_m - s.pos_ned_m[2]
        integ += e / 36
        c = base - 0.15 * e - 0.08 * integ + 0.12 * s.vel_ned_mps[2]
        f.command(_cmd(min(max(c, 0.0), 1.0)))
        f.step(10)
        hist.append(c)
    return float(np.mean(hist[-36:]))


def test_hover_thrust_in_documented_band():
    f = QuadrotorFdm()
    thrust = _hold_altitude(f, 4.0, 12.0)
    s = f.state()
    assert s.pos_ned_m[2] == pytest.approx(-4.0, abs=0.05)
    assert abs(s.vel_ned_mps[2]) < 0.05
    assert HOVER_BAND[0] < thrust < HOVER_BAND[1]
    assert s.ground_effect_gain == pytest.approx(1.0, abs=2e-3)
    assert s.thrust_n == pytest.approx(1.4 * 9.81, rel=0.02)


@pytest.mark.parametrize("thrust", [0.0, 0.2, DEADBAND])
def test_dead_band_props_idle_vehicle_stays(thrust):
    f = QuadrotorFdm()
    f.command(_cmd(thrust, roll_rad=0.3, pitch_rad=-0.3, yaw_rate_radps=1.0))
    f.step(3 * 360)
    s = f.state()
    assert s.on_ground
    assert s.motor_cmd_norm == pytest.approx([0.05] * 4, abs=1e-6)  # idle, no attitude action
    assert s.agl_m == pytest.approx(REST_AGL_M, abs=2e-3)
    assert np.abs(s.euler_rad).max() < 1e-3


def test_just_above_dead_band_motors_respond():
    f = QuadrotorFdm()
    f.command(_cmd(DEADBAND + 0.05))
    f.step(360)
    assert f.state().motor_cmd_norm.min() > 0.1


def test_ground_effect_gain_follows_cheeseman_bennett():
    f = QuadrotorFdm()
    f.step(36)
    z = REST_AGL_M + ROTOR_ABOVE_CG_M
    expected = 1.0 / (1.0 - (ROTOR_RADIUS_M / (4 * z)) ** 2)
    assert f.state().ground_effect_gain == pytest.approx(expected, rel=0.01)
    assert 1.10 < expected < 1.15
    for h in (0.3, 1.0, 10.0):
        g = QuadrotorFdm()
        g.set_property("ic/h-agl-ft", h * M_TO_FT)
        g._fdm.run_ic()
        g.step(1)
        z = h + ROTOR_ABOVE_CG_M
        want = 1.0 / (1.0 - (ROTOR_RADIUS_M / (4 * z)) ** 2)
        assert g.state().ground_effect_gain == pytest.approx(want, rel=1e-3)
    assert want == pytest.approx(1.0, abs=1e-3)


def test_ground_effect_bounded_and_can_be_disabled():
    f = QuadrotorFdm()
    f.set_property("ic/h-agl-ft", 0.0)  # rotors 2.5 cm above ground: clamped
    f._fdm.run_ic()
    f.step(1)
    assert f.state().ground_effect_gain == pytest.approx(1.25, abs=1e-4)
    g = QuadrotorFdm()
    g.set_property("fcs/smp/ground-effect-enable", 0.0)
    g.step(1)
    assert g.state().ground_effect_gain == 1.0


def test_take_off_trap_liftoff_thrust_too_low_out_of_ground_effect():
    """The paper's take-off situation: what lifts off only hovers inside ground effect."""
    below = QuadrotorFdm()
    below.command(_cmd(LIFTOFF - 0.004))
    below.step(4 * 360)
    assert below.state().agl_m < REST_AGL_M + 0.005  # still sitting

    f = QuadrotorFdm()
    f.command(_cmd(LIFTOFF + 0.004))
    top = 0.0
    for _ in range(10 * 36):
        f.step(10)
        top = max(top, f.state().agl_m)
    s = f.state()
    assert not s.on_ground  # it did lift off ...
    assert top < 0.25  # ... but floats a few cm up, held by ground effect only
    assert s.ground_effect_gain > 1.03
    # out of ground effect the same command sinks
    g = QuadrotorFdm()
    g.set_property("ic/h-agl-ft", 3.0 * M_TO_FT)
    g._fdm.run_ic()
    g.command(_cmd(LIFTOFF + 0.004))
    g.step(2 * 360)
    assert g.state().vel_ned_mps[2] > 0.3


def test_rest_30_s_no_drift_no_jitter():
    f = QuadrotorFdm()
    z, xy = [], []
    for _ in range(30 * 36):
        f.step(10)
        s = f.state()
        z.append(s.pos_ned_m[2])
        xy.append(np.hypot(s.pos_ned_m[0], s.pos_ned_m[1]))
        assert s.on_ground
    assert max(z) - min(z) < 2e-3
    assert max(xy) < 2e-3
    assert np.abs(f.state().vel_ned_mps).max() < 1e-3


def test_soft_touch_down_no_crash():
    f = QuadrotorFdm()
    _hold_altitude(f, 1.5, 6.0)
    det = CrashDetector()
    for _ in range(12 * 36):  # descend slowly at ~0.5 m/s
        s = f.state()
        c = 0.627 - 0.2 * (0.5 - s.vel_ned_mps[2])
        f.command(_cmd(c if not s.on_ground else 0.0))
        f.step(10)
        assert not det.update(f.state())
    s = f.state()
    assert s.on_ground
    assert abs(s.agl_m - REST_AGL_M) < 3e-3
    assert np.abs(s.vel_ned_mps).max() < 0.01


def test_hard_impact_15_m_drop_no_blow_up_crash_detected():
    f = QuadrotorFdm()
    f.set_property("ic/h-agl-ft", 15.0 * M_TO_FT)
    f._fdm.run_ic()
    det = CrashDetector()
    touched, top_after, vmax = False, 0.0, 0.0
    for _ in range(6 * 360):
        f.step(1)
        s = f.state()
        det.update(s)
        assert np.all(np.isfinite(s.pos_ned_m)) and np.all(np.isfinite(s.vel_ned_mps))
        vmax = max(vmax, float(np.linalg.norm(s.vel_ned_mps)))
        touched = touched or s.on_ground
        if touched:
            top_after = max(top_after, s.agl_m)
    assert touched
    assert det.crashed and "touch-down" in det.reason
    assert vmax < 20.0  # ~ free-fall speed, no blow-up
    assert top_after < 1.0
    assert f.state().agl_m == pytest.approx(REST_AGL_M, abs=3e-3)


def test_roll_step_response():
    f = QuadrotorFdm()
    thrust = _hold_altitude(f, 5.0, 6.0)
    f.command(_cmd(thrust, roll_rad=0.3))
    phi = []
    for _ in range(360):
        f.step(1)
        phi.append(f.state().euler_rad[0])
    phi = np.array(phi)
    t = np.arange(1, 361) / 360
    outside = np.nonzero(np.abs(phi - 0.3) > 0.03)[0]
    settle = t[outside[-1]] if len(outside) else 0.0
    assert settle < 0.3
    assert phi.max() < 0.3 * 1.10  # little overshoot
    assert phi[-1] == pytest.approx(0.3, abs=0.01)


def test_body_rate_mode():
    f = QuadrotorFdm()
    thrust = _hold_altitude(f, 5.0, 5.0)
    f.command(_cmd(thrust, attitude_mode=AttitudeMode.BODY_RATE, pitch_rate_radps=1.0))
    f.step(108)  # 0.3 s
    assert f.state().rates_frd_radps[1] == pytest.approx(1.0, abs=0.1)


def test_motor_lag_time_constant():
    """Thrust response to a thrust_norm step: ESC lag (10 ms) + rotor spin-up, ~65 ms total."""
    f = QuadrotorFdm()
    f.set_property("fcs/smp/ground-effect-enable", 0.0)
    f.command(_cmd(0.55))
    f.step(720)
    t0 = f.state().thrust_n
    f.command(_cmd(0.60))
    thrust = []
    for _ in range(360):
        f.step(1)
        thrust.append(f.state().thrust_n)
    t1 = thrust[-1]
    i63 = next(i for i, v in enumerate(thrust) if v - t0 >= 0.632 * (t1 - t0))
    tau = (i63 + 1) / 360
    assert 0.045 < tau < 0.085, tau
    # the ESC stage alone (motor command after lag) is first order with tau = 1/c1 = 10 ms
    assert f.get_property("fcs/smp/gain/motor-lag-c1") == 100.0


def test_body_drag_push_decays():
    f = QuadrotorFdm()
    thrust = _hold_altitude(f, 5.0, 5.0)
    f.command(_cmd(thrust))
    f.set_external_force_ned([3.0, 0.0, 0.0])
    f.step(360)
    f.set_external_force_ned([0.0, 0.0, 0.0])
    v_push = f.state().vel_ned_mps[0]
    assert v_push > 1.0
    f.step(3 * 360)
    v_later = f.state().vel_ned_mps[0]
    assert 0.0 < v_later < 0.7 * v_push
    # terminal speed under a steady 10 N push is finite and sane (drag 0.25 v + 0.0245 v^2)
    g = QuadrotorFdm()
    _hold_altitude(g, 5.0, 4.0)
    g.set_external_force_ned([10.0, 0.0, 0.0])
    g.step(40 * 360)
    v = g.state().vel_ned_mps[0]
    expected = (-0.25 + math.sqrt(0.25**2 + 4 * 0.0245 * 10.0)) / (2 * 0.0245)
    assert v == pytest.approx(expected, rel=0.15)
