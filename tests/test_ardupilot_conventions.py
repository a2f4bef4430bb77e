"""ArduPilot conventions in-process: fly's ArduPilotFlavor (GUID_OPTIONS read / refuse / write
with echo check) and the vehicle's ArduCopterConventions + Commander (modes, PreArm, thrust
semantics, GUID_TIMEOUT, FS_GCS)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from controllers.link.flavor import ArduPilotFlavor, Px4Flavor, flavor_for
from harness.autopilot.ardupilot import ArduCopterConventions
from harness.autopilot.commander import Commander
from harness.autopilot.modes import FlightMode
from harness.autopilot.params import ParameterTable
from harness.dynamics.state import IDLE_COMMAND, VehicleState


def param_value(name: str, value: float, param_type: int = 6):
    return SimpleNamespace(
        get_type=lambda: "PARAM_VALUE", param_id=name, param_value=value, param_type=param_type
    )


def bound(allow_write=False) -> ArduPilotFlavor:
    f = flavor_for(3)
    assert isinstance(f, ArduPilotFlavor)
    f.bind(1, 1)
    f.allow_param_write = allow_write
    return f


def test_flavor_detection():
    assert isinstance(flavor_for(12), Px4Flavor) and not flavor_for(12).mode_before_arm
    ap = flavor_for(3)
    assert ap.mode_before_arm and not ap.streams_by_default
    spec = ap.attitude_mode_command()
    assert spec.command_id == 176 and spec.params[:2] == (1.0, 20.0)
    assert ap.land_commands()[0].params[:2] == (1.0, 9.0)
    assert ap.mode_name(20) == "GUIDED_NOGPS" and ap.is_attitude_mode(20)
    assert not ap.is_attitude_mode(4) and ap.is_landing_mode(9)
    assert ap.arm_retryable(4) and not flavor_for(12).arm_retryable(4)


def test_guid_options_read_then_refuse():
    f = bound()
    sent = f.outgoing(0.0)
    names = [a[1][2] for a in sent]
    assert names == [
        b"GUID_OPTIONS", b"MOT_THST_HOVER", b"SIM_THR_DEADBAND", b"GUID_TIMEOUT", b"FS_GCS_ENABLE"
    ]  # fmt: skip
    assert all(m == "param_request_read_send" and a[3] == -1 for m, a in sent)
    assert f.outgoing(0.5) == []  # retry only after 1 s of vehicle time
    assert f.preflight_problem() is not None and f.refusal() is None
    f.on_param_value(param_value("GUID_OPTIONS", 0.0))
    assert not f.thrust_is_raw()
    msg = f.refusal()
    assert msg and "GUID_OPTIONS = 0" in msg and "climb-rate demand" in msg
    assert "--allow-param-write" in msg
    assert not any(m == "param_set_send" for m, _ in f.outgoing(2.0))  # never writes unasked


def test_guid_options_unreadable_refused():
    f = bound()
    for i in range(10):
        f.outgoing(float(i))
    msg = f.refusal()
    assert msg and "no PARAM_VALUE for GUID_OPTIONS after 5 requests" in msg


def test_guid_options_bit3_set_flies():
    f = bound()
    f.on_param_value(param_value("GUID_OPTIONS", 8.0))
    assert f.thrust_is_raw() and f.refusal() is None
    assert "MOT_THST_HOVER" in f.preflight_problem()  # the thrust model is read before arming
    f.on_param_value(param_value("MOT_THST_HOVER", 0.39, param_type=9))
    for t in range(7):  # a real ArduCopter has no SIM_THR_DEADBAND: given up after 5 requests
        f.outgoing(float(t))
    assert f.preflight_problem() is None and f.refusal() is None
    assert "raw thrust" in f.pop_notes()[0]
    model = f.thrust_model()
    assert (model.hover_norm, model.idle_norm) == (0.39, 0.0) and "(no dead band)" in model.source


def test_thrust_model_of_our_vehicle_is_the_reference():
    """sitl vehicle reports its dead band: fly's policies then keep their built-in numbers
    bit for bit (the learner's runs on our airframe keep their bytes)."""
    from controllers.policies.base import REFERENCE_THRUST

    f = flavor_for(12)
    f.bind(1, 1)
    f.on_param_value(param_value("MPC_THR_HOVER", 0.63, param_type=9))
    f.on_param_value(param_value("SIM_THR_DEADBAND", 0.40, param_type=9))
    model = f.thrust_model()
    assert model.same_numbers(REFERENCE_THRUST)
    assert model.from_model(0.61, REFERENCE_THRUST) == 0.61
    px4_sih = type(model)(hover_norm=0.5)
    assert px4_sih.from_model(REFERENCE_THRUST.hover_norm, REFERENCE_THRUST) == pytest.approx(0.5)
    assert px4_sih.from_model(0.40, REFERENCE_THRUST) == 0.0  # the dead band edge: no lift


def test_allow_param_write_sets_bit3_and_waits_for_echo():
    f = bound(allow_write=True)
    f.outgoing(0.0)
    f.on_param_value(param_value("GUID_OPTIONS", 2.0))
    writes = [a for m, a in f.outgoing(1.0) if m == "param_set_send"]
    assert writes == [(1, 1, b"GUID_OPTIONS", 10.0, 6)]  # other bits kept, INT32
    assert f.preflight_problem() is not None  # not before the echo
    f.on_param_value(param_value("GUID_OPTIONS", 10.0))
    assert f.thrust_is_raw() and f.refusal() is None
    assert "GUID_OPTIONS" not in f.preflight_problem()  # only the thrust model is left to read
    assert any("GUID_OPTIONS set to 10 (was 2" in n for n in f.pop_notes())


def test_param_write_not_accepted_refused():
    f = bound(allow_write=True)
    f.on_param_value(param_value("GUID_OPTIONS", 0.0))
    for i in range(8):
        f.outgoing(float(i))
        f.on_param_value(param_value("GUID_OPTIONS", 0.0))  # vehicle echoes the old value
    msg = f.refusal()
    assert msg and "did not accept the write" in msg


# ---------------------------------------------------------------- the simulated ArduCopter
def state(t=0.0, z=0.0, vz=0.0, on_ground=True) -> VehicleState:
    return VehicleState(
        time_s=t, pos_ned_m=np.array([0.0, 0.0, z]), vel_ned_mps=np.array([0.0, 0.0, vz]),
        accel_ned_mps2=np.zeros(3), quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
        euler_rad=np.zeros(3), rates_frd_radps=np.zeros(3),
        specific_force_frd_mps2=np.array([0.0, 0.0, -9.81]), agl_m=-z, lat_deg=52.5,
        lon_deg=13.3, alt_msl_m=50.0 - z, motor_cmd_norm=np.zeros(4), thrust_n=0.0,
        ground_effect_gain=1.0, on_ground=on_ground,
    )  # fmt: skip


@pytest.fixture
def ap():
    conv = ArduCopterConventions()
    params = ParameterTable.px4_defaults()
    for spec in conv.extra_params():
        params.add(spec)
    c = Commander(params, conventions=conv)
    c.update(0.0, state(), False)
    return c


def test_boot_mode_and_mode_numbers(ap):
    conv = ap.conventions
    assert ap.mode is FlightMode.STABILIZED and conv.custom_mode(ap.mode, ap.mode_number) == 0
    assert ap.handle_command(0.1, 176, [1, 4, 0, 0, 0, 0, 0], None) == 0
    assert ap.mode is FlightMode.GUIDED and conv.custom_mode(ap.mode, ap.mode_number) == 4
    assert ap.handle_set_mode(0.2, 1, 5) == 0
    assert conv.custom_mode(ap.mode, ap.mode_number) == 5
    assert conv.mode_name(ap.mode, ap.mode_number) == "LOITER"
    assert ap.handle_set_mode(0.3, 1, 20) == 0 and ap.mode is FlightMode.OFFBOARD
    assert ap.handle_set_mode(0.4, 1, 3) == 4  # AUTO: FAILED


def test_prearm_then_arm_in_guided_nogps_without_setpoints(ap):
    ap.handle_set_mode(0.1, 1, 20)
    ap.update(0.5, state(0.5), False)
    assert not ap.armable
    assert ap.handle_command(0.5, 400, [1], None) == 4  # FAILED
    assert (2, "PreArm: EKF attitude is bad") in ap.pop_statustexts()
    ap.update(2.5, state(2.5), False)
    assert ap.armable
    assert ap.handle_command(2.5, 400, [1], None) == 0 and ap.armed


def test_arming_check_0_skips_prearm(ap):
    ap.params.set("ARMING_CHECK", 0)
    ap.update(0.5, state(0.5), False)
    assert ap.armable


def _armed_guided_nogps(ap, guid_options: int):
    ap.params.set("GUID_OPTIONS", guid_options)
    ap.handle_set_mode(0.1, 1, 20)
    ap.update(2.5, state(2.5), False)
    assert ap.handle_command(2.5, 400, [1], None) == 0


def _setpoint(ap, t, thrust, roll=0.0):
    from harness.autopilot.commander import AttitudeSetpoint

    q = (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)
    assert ap.handle_setpoint(t, AttitudeSetpoint(q, (0.0, 0.0, 0.0), thrust, 7))


def test_thrust_semantics_and_guid_timeout(ap):
    _armed_guided_nogps(ap, 0)
    _setpoint(ap, 2.6, 0.5)
    assert ap.inner_loop_command(2.6, state(2.6)) == IDLE_COMMAND  # 0.5 = climb 0: stays down
    # in the air: 0.5 holds (thrust near hover), raw 0.5 would be far below hover
    air = state(3.0, z=-2.0, on_ground=False)
    ap.landed = False
    _setpoint(ap, 3.0, 0.5, roll=0.1)
    cmd = ap.inner_loop_command(3.0, air)
    assert abs(cmd.roll_rad - 0.1) < 1e-6 and 0.6 < cmd.thrust_norm < 0.7
    ap.params.set("GUID_OPTIONS", 8)
    cmd = ap.inner_loop_command(3.0, air)
    assert cmd.thrust_norm == pytest.approx(0.5)  # raw
    # no target for GUID_TIMEOUT (3 s): level, climb 0 (hover thrust), mode unchanged
    cmd = ap.inner_loop_command(6.5, state(6.5, z=-2.0, on_ground=False))
    assert cmd.roll_rad == 0.0 and 0.6 < cmd.thrust_norm < 0.7
    assert ap.mode is FlightMode.OFFBOARD and ap.armed


def test_gcs_failsafe(ap):
    conv = ap.conventions
    _armed_guided_nogps(ap, 8)
    conv.on_heartbeat(2.6, 255, ap.params)
    ap.landed = False
    ap.update(10.0, state(10.0, z=-2.0, on_ground=False), False)
    assert ap.mode is FlightMode.OFFBOARD  # FS_GCS_ENABLE = 0: nothing
    ap.params.set("FS_GCS_ENABLE", 1)
    ap.update(10.1, state(10.1, z=-2.0, on_ground=False), False)
    assert ap.mode is FlightMode.RTL and conv.custom_mode(ap.mode, ap.mode_number) == 6
    assert (2, "GCS Failsafe") in ap.pop_statustexts()


def test_guid_options_cleared_in_flight_is_noticed():
    f = bound()
    f.on_param_value(param_value("GUID_OPTIONS", 8.0))
    assert f.thrust_is_raw()
    f.on_param_value(param_value("GUID_OPTIONS", 0.0))  # somebody else changed it: broadcast
    assert not f.thrust_is_raw()
