"""QuadrotorFdm wrapper: interface, conventions, validation, determinism, speed (real JSBSim)."""

import math
import time

import numpy as np
import pytest

from aircraft import AIRCRAFT_DIR, DEFAULT_AIRCRAFT
from harness.dynamics.fdm import MAX_TILT_RAD, REST_AGL_M, FdmConfig, QuadrotorFdm
from harness.dynamics.state import AttitudeMode, InnerLoopCommand, VehicleState, YawMode

HOVER = 0.627


def test_aircraft_package():
    assert DEFAULT_AIRCRAFT == "smp_quad"
    assert (AIRCRAFT_DIR / "smp_quad" / "smp_quad.xml").is_file()


def test_initial_state_on_ground_at_rest():
    f = QuadrotorFdm()
    s = f.state()
    assert isinstance(s, VehicleState)
    assert f.dt_s == pytest.approx(1 / 360)
    assert s.time_s == 0.0
    assert s.on_ground
    assert s.pos_ned_m == pytest.approx([0, 0, 0], abs=1e-9)
    assert s.vel_ned_mps == pytest.approx([0, 0, 0], abs=1e-9)
    assert s.agl_m == pytest.approx(REST_AGL_M, abs=1e-3)
    assert s.lat_deg == pytest.approx(52.5134)
    assert s.lon_deg == pytest.approx(13.3266)
    assert s.alt_msl_m == pytest.approx(50.0 + REST_AGL_M, abs=1e-3)
    assert s.quat_wxyz == pytest.approx([1, 0, 0, 0], abs=1e-9)
    f.step(360)
    s = f.state()
    assert s.time_s == pytest.approx(1.0)
    assert s.specific_force_frd_mps2 == pytest.approx([0, 0, -9.81], abs=0.02)
    assert s.accel_ned_mps2 == pytest.approx([0, 0, 0], abs=0.02)
    assert s.motor_cmd_norm == pytest.approx([0.05] * 4, abs=1e-3)  # idle


def test_physics_hz_configurable():
    f = QuadrotorFdm(FdmConfig(physics_hz=720.0, origin_alt_msl_m=300.0))
    assert f.dt_s == pytest.approx(1 / 720)
    f.step(720)
    s = f.state()
    assert s.time_s == pytest.approx(1.0)
    assert s.alt_msl_m == pytest.approx(300.0 + REST_AGL_M, abs=3e-3)
    assert s.on_ground


@pytest.mark.parametrize(
    "field", ["roll_rad", "pitch_rad", "yaw_rad", "yaw_rate_radps", "thrust_norm",
              "roll_rate_radps", "pitch_rate_radps"],
)  # fmt: skip
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_command_rejected(field, bad):
    f = QuadrotorFdm()
    with pytest.raises(ValueError, match=field):
        f.command(InnerLoopCommand(**{field: bad}))


def test_commands_clamped():
    f = QuadrotorFdm()
    f.command(InnerLoopCommand(roll_rad=3.0, pitch_rad=-3.0, thrust_norm=7.0, yaw_rad=4.0))
    assert f.get_property("fcs/smp/roll-cmd-rad") == pytest.approx(MAX_TILT_RAD)
    assert f.get_property("fcs/smp/pitch-cmd-rad") == pytest.approx(-MAX_TILT_RAD)
    assert f.get_property("fcs/smp/thrust-cmd-norm") == 1.0
    assert f.get_property("fcs/smp/yaw-cmd-rad") == pytest.approx(4.0 - 2 * math.pi)
    f.command(InnerLoopCommand(thrust_norm=-1.0, yaw_mode=YawMode.ANGLE,
                               attitude_mode=AttitudeMode.BODY_RATE))  # fmt: skip
    assert f.get_property("fcs/smp/thrust-cmd-norm") == 0.0
    assert f.get_property("fcs/smp/yaw-mode") == 0.0
    assert f.get_property("fcs/smp/attitude-mode") == 1.0


def test_other_inputs_validated():
    f = QuadrotorFdm()
    with pytest.raises(ValueError, match="force"):
        f.set_external_force_ned([0.0, math.nan, 0.0])
    with pytest.raises(ValueError, match="wind"):
        f.set_wind_ned([math.inf, 0.0, 0.0])
    with pytest.raises(ValueError):
        f.set_motor_gain(4, 1.0)
    with pytest.raises(ValueError):
        f.set_mass_kg(-1.0)


def _hover_fdm(alt_m=3.0, seconds=6.0):
    f = QuadrotorFdm()
    integ = 0.0
    for _ in range(int(seconds * 36)):
        s = f.state()
        e = -alt_m - s.pos_ned_m[2]
        integ += e / 36
        f.command(InnerLoopCommand(thrust_norm=HOVER - 0.15 * e - 0.08 * integ
                                   + 0.12 * s.vel_ned_mps[2]))  # fmt: skip
        f.step(10)
    return f


def test_external_force_ned_and_wind_directions():
    f = _hover_fdm()
    s0 = f.state()
    f.set_external_force_ned([2.0, -1.0, 0.0])
    f.step(180)
    s = f.state()
    dv = s.vel_ned_mps - s0.vel_ned_mps
    assert dv[0] > 0.3 and dv[1] < -0.15
    f.set_external_force_ned([0.0, 0.0, 0.0])
    g = _hover_fdm()
    g.set_wind_ned([0.0, 5.0, 0.0])  # air moves east: drag pushes the vehicle east
    g.step(360)
    assert g.state().vel_ned_mps[1] > 0.2


def test_motor_gain_and_payload():
    f = _hover_fdm()
    f.set_motor_gain(0, 0.0)
    f.step(20)
    s = f.state()
    assert s.motor_cmd_norm[0] == 0.0
    assert s.motor_cmd_norm[1] > 0.3
    g = QuadrotorFdm()
    m0 = g.mass_kg
    g.set_mass_kg(0.5)
    g.step(1)  # JSBSim's mass balance updates on the next step
    assert g.mass_kg == pytest.approx(m0 + 0.5)
    assert m0 == pytest.approx(1.4)
    g.command(InnerLoopCommand(thrust_norm=HOVER + 0.02))  # lifts the bare vehicle ...
    g.step(720)
    assert g.state().agl_m < 0.07  # ... not with 0.5 kg payload


def test_yaw_wrap_and_state_conventions():
    f = _hover_fdm()
    f.command(InnerLoopCommand(thrust_norm=HOVER, yaw_mode=YawMode.ANGLE, yaw_rad=3.0))
    f.step(720)
    f.command(InnerLoopCommand(thrust_norm=HOVER, yaw_mode=YawMode.ANGLE, yaw_rad=-3.0))
    yaws = []
    for _ in range(72):
        f.step(10)
        yaws.append(f.state().euler_rad[2])
    s = f.state()
    # the short way from +3.0 to -3.0 crosses +-pi, never passes through 0
    assert min(abs(y) for y in yaws) > 2.5
    assert s.euler_rad[2] == pytest.approx(-3.0, abs=0.03)
    # quaternion matches Euler angles, body->NED
    from harness.dynamics import frames

    assert frames.quat_to_euler(s.quat_wxyz) == pytest.approx(s.euler_rad, abs=1e-9)
    assert s.thrust_n == pytest.approx(1.4 * 9.81, rel=0.05)
    assert not s.on_ground


def test_deterministic_bitwise():
    def run():
        f = QuadrotorFdm()
        out = []
        for k in range(150):
            c = 0.65 + 0.05 * math.sin(k / 7.0)
            f.command(InnerLoopCommand(thrust_norm=c, roll_rad=0.1 * math.sin(k / 5.0)))
            f.step(10)
            s = f.state()
            out.append(np.concatenate([s.pos_ned_m, s.vel_ned_mps, s.quat_wxyz, s.rates_frd_radps]))
        return np.array(out)

    a, b = run(), run()
    assert np.array_equal(a, b)
    assert a.tobytes() == b.tobytes()


def test_wrapper_overhead_small():
    """state() + command() must cost much less than the 10 physics steps of a control tick."""
    f = _hover_fdm(seconds=1.0)
    cmd = InnerLoopCommand(thrust_norm=HOVER)
    n = 300
    best_raw = best_tick = math.inf
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(n):
            f.step(10)
        best_raw = min(best_raw, time.perf_counter() - t)
        t = time.perf_counter()
        for _ in range(n):
            f.command(cmd)
            f.step(10)
            f.state()
        best_tick = min(best_tick, time.perf_counter() - t)
    # target: < 100 us per tick where 10 raw steps cost ~65 us; relative, so machine load cancels
    assert best_tick < 1.7 * best_raw, (best_tick / n * 1e6, best_raw / n * 1e6)


def test_reported_dead_band_is_the_models():
    """SIM_THR_DEADBAND (what fly reads to build its thrust model) is the JSBSim model's own
    fcs/smp/deadband-norm: the two cannot drift apart."""
    from harness.autopilot.params import ParameterTable

    f = QuadrotorFdm()
    model_value = f.get_property("fcs/smp/deadband-norm")
    assert ParameterTable.px4_defaults()["SIM_THR_DEADBAND"] == pytest.approx(model_value)
