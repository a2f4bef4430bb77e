"""Commander on the real QuadrotorFdm (no network): arming rules, offboard signal, failsafes,
auto-disarm, land detector, the internal TAKEOFF/HOLD/LAND controller, setpoint validation."""

import math

import pytest
from commandersim import DT, CommanderSim

from harness.autopilot.commander import (
    LANDED_IN_AIR,
    LANDED_ON_GROUND,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    MAV_STATE_CRITICAL,
    MAV_STATE_POWEROFF,
    MAV_STATE_STANDBY,
    AttitudeSetpoint,
    ManualSetpoint,
)
from harness.autopilot.modes import FlightMode, custom_mode, from_custom_mode

NAN = math.nan
ARM = [1.0] + [NAN] * 6
DISARM = [0.0] + [NAN] * 6
OFFBOARD = [1 | 128 | 32, 6, 0, NAN, NAN, NAN, NAN]
LEVEL_Q = (1.0, 0.0, 0.0, 0.0)


class Sim(CommanderSim):
    def tick(self, n=1, setpoint=None, crashed=False):
        def feed(sim):
            sim.c.handle_setpoint(sim.now, setpoint)

        for _ in range(n):
            self.step(feed if setpoint is not None else None, crashed)
        self.state = self.fdm.state()


def thrust_sp(t):
    return AttitudeSetpoint(LEVEL_Q, (0.0, 0.0, 0.0), t, type_mask=0x07)


def test_mode_encoding_matches_px4():
    assert custom_mode(FlightMode.OFFBOARD) == 393216
    assert custom_mode(FlightMode.HOLD) == 0x03040000
    assert from_custom_mode(custom_mode(FlightMode.LAND)) is FlightMode.LAND


def test_arm_disarm_and_result_codes():
    s = Sim()
    assert s.cmd(400, [NAN] * 7) == MAV_RESULT_DENIED  # NaN param1 is not a valid action
    assert s.cmd(400, ARM) == MAV_RESULT_ACCEPTED
    assert s.c.armed
    assert s.cmd(400, ARM) == MAV_RESULT_ACCEPTED  # already armed
    assert s.cmd(400, DISARM) == MAV_RESULT_ACCEPTED
    assert not s.c.armed
    assert s.cmd(31000, [0] * 7) == MAV_RESULT_UNSUPPORTED
    assert s.cmd(420, [0, 1, 0, 0, 0, 0, 0]) == MAV_RESULT_DENIED  # SYS_FAILURE_EN = 0


def test_arming_refused_in_land_and_offboard_without_signal():
    s = Sim()
    assert s.cmd(21, [NAN] * 7) == MAV_RESULT_ACCEPTED  # LAND
    assert s.cmd(400, ARM) == MAV_RESULT_TEMPORARILY_REJECTED
    texts = [t for _, t in s.c.pop_statustexts()]
    assert any("Arming denied" in t for t in texts)
    assert s.cmd(400, [1, 21196, NAN, NAN, NAN, NAN, NAN]) == MAV_RESULT_ACCEPTED  # forced


def test_offboard_needs_signal_one_setpoint_suffices_and_expires():
    s = Sim()
    assert s.cmd(176, OFFBOARD) == MAV_RESULT_TEMPORARILY_REJECTED
    assert s.c.handle_setpoint(s.now, thrust_sp(0.3))
    assert s.cmd(176, OFFBOARD) == MAV_RESULT_ACCEPTED
    assert s.c.mode is FlightMode.OFFBOARD
    s.cmd(176, [1, 4, 3, 0, 0, 0, 0])  # back to HOLD
    s.tick(round(1.1 / DT))  # older than COM_OF_LOSS_T
    assert s.cmd(176, OFFBOARD) == MAV_RESULT_TEMPORARILY_REJECTED


@pytest.mark.parametrize(
    ("action", "expected"), [(5, FlightMode.HOLD), (0, FlightMode.HOLD), (4, FlightMode.LAND)]
)
def test_offboard_loss_failsafe(action, expected):
    s = Sim(COM_OBL_RC_ACT=action)
    s.c.handle_setpoint(s.now, thrust_sp(0.66))
    assert s.cmd(400, ARM) == MAV_RESULT_ACCEPTED
    assert s.cmd(176, OFFBOARD) == MAV_RESULT_ACCEPTED
    s.tick(round(2.0 / DT), setpoint=thrust_sp(0.66))
    assert s.c.landed_state == LANDED_IN_AIR
    z_climb = s.state.pos_ned_m[2]
    assert z_climb < -1.0
    t_last = s.now
    s.tick(round(0.9 / DT))
    assert s.c.mode is FlightMode.OFFBOARD  # still inside COM_OF_LOSS_T
    s.tick(round(0.2 / DT) + 1)
    assert s.c.mode is expected and s.c.failsafe
    assert s.now - t_last >= 1.0
    assert s.c.system_status == MAV_STATE_CRITICAL
    assert any("offboard lost" in t for _, t in s.c.pop_statustexts())
    if expected is FlightMode.LAND:
        s.tick(round(30 / DT))
        assert not s.c.armed and s.c.landed_state == LANDED_ON_GROUND
    else:
        s.tick(round(4 / DT))
        assert s.c.armed and s.c.landed_state == LANDED_IN_AIR
        z0 = s.state.pos_ned_m[2]
        s.tick(round(3 / DT))
        assert abs(s.state.pos_ned_m[2] - z0) < 0.3  # holds altitude


def test_auto_disarm_preflight_after_10_s():
    s = Sim()
    assert s.cmd(400, ARM) == MAV_RESULT_ACCEPTED
    s.tick(round(9.5 / DT))
    assert s.c.armed
    s.tick(round(0.6 / DT))
    assert not s.c.armed
    assert any("auto preflight" in t for _, t in s.c.pop_statustexts())


def test_takeoff_hold_land_with_internal_controller():
    s = Sim()
    assert s.cmd(400, ARM) == MAV_RESULT_ACCEPTED
    assert s.cmd(22, [NAN] * 7) == MAV_RESULT_ACCEPTED
    s.tick(round(6 / DT))
    assert s.c.mode is FlightMode.HOLD
    assert -2.8 < s.state.pos_ned_m[2] < -2.2  # MIS_TAKEOFF_ALT 2.5 m
    assert abs(s.c.hover_thrust_estimate - 0.627) < 0.03
    assert s.cmd(21, [NAN] * 7) == MAV_RESULT_ACCEPTED
    s.tick(round(1.5 / DT))
    assert s.state.vel_ned_mps[2] == pytest.approx(0.7, abs=0.1)  # MPC_LAND_SPEED
    s.tick(round(5 / DT))
    assert not s.c.armed and s.c.landed_state == LANDED_ON_GROUND


def test_setpoint_validation_nan_rejected_and_clamped():
    s = Sim()
    bad = [
        AttitudeSetpoint((NAN, 0, 0, 0), (0, 0, 0), 0.5),
        AttitudeSetpoint((0, 0, 0, 0), (0, 0, 0), 0.5),
        AttitudeSetpoint(LEVEL_Q, (0, 0, 0), NAN, type_mask=7),
        AttitudeSetpoint(LEVEL_Q, (NAN, 0, 0), 0.5, type_mask=128),
        ManualSetpoint(NAN, 0, 0.5, 0),
    ]
    for sp in bad:
        assert not s.c.handle_setpoint(s.now, sp)
    assert s.c.stats.setpoints_rejected == 5
    assert not s.c.offboard_signal_at(s.now)
    assert s.c.handle_setpoint(s.now, AttitudeSetpoint(LEVEL_Q, (0, 0, 0), 1.7, type_mask=7))
    assert s.c.stats.setpoints_clamped == 1
    s.c.handle_setpoint(s.now, AttitudeSetpoint(LEVEL_Q, (9.0, 0, 0), 0.5, type_mask=128))
    s.cmd(400, ARM)
    assert s.cmd(176, OFFBOARD) == MAV_RESULT_ACCEPTED
    cmd = s.c.inner_loop_command(s.now, s.state)
    assert cmd.roll_rate_radps == pytest.approx(math.radians(220))
    assert all(math.isfinite(v) for v in (cmd.roll_rad, cmd.pitch_rad, cmd.thrust_norm))


def test_crash_disarms_and_blocks_arming():
    s = Sim()
    s.cmd(400, ARM)
    s.tick(1, crashed=True)
    assert not s.c.armed and s.c.crashed
    assert s.c.system_status == MAV_STATE_CRITICAL
    assert any(t == "crash detected" for _, t in s.c.pop_statustexts())
    assert s.cmd(400, ARM) == MAV_RESULT_TEMPORARILY_REJECTED
    s.c.reset()
    assert s.cmd(400, ARM) == MAV_RESULT_ACCEPTED


def test_power_off_is_announced_once_and_overrides_other_states():
    s = Sim()
    assert s.c.system_status == MAV_STATE_STANDBY
    seq = s.c.change_seq
    s.c.power_off()
    s.c.power_off()
    assert s.c.system_status == MAV_STATE_POWEROFF
    assert s.c.change_seq == seq + 1  # one HEARTBEAT forced, not one per call
    s.tick(1, crashed=True)
    assert s.c.system_status == MAV_STATE_POWEROFF


def test_disarm_in_air_refused_unless_forced():
    s = Sim()
    s.c.handle_setpoint(s.now, thrust_sp(0.66))
    s.cmd(400, ARM)
    s.cmd(176, OFFBOARD)
    s.tick(round(1.0 / DT), setpoint=thrust_sp(0.66))
    assert not s.c.landed
    assert s.cmd(400, DISARM) == MAV_RESULT_TEMPORARILY_REJECTED
    assert s.cmd(400, [0, 21196, NAN, NAN, NAN, NAN, NAN]) == MAV_RESULT_ACCEPTED
    assert not s.c.armed
