"""The position controller and the position-controlled modes on the real QuadrotorFdm (no
network; issue 19): hold accuracy, goto arrival, orbit radius, RTL landing at home, the
take-off gate, the pieces' maths (constrain_xy, the straight-line reference, PX4's reading of
SET_POSITION_TARGET_* frames and type masks) and the refusals."""

from __future__ import annotations

import itertools
import math

import pytest
from commandersim import DT, CommanderSim

from harness.autopilot.commander import PositionTarget
from harness.autopilot.geo import global_to_local, local_to_global
from harness.autopilot.modes import FlightMode
from harness.autopilot.position_control import constrain_xy
from harness.autopilot.position_targets import to_local
from harness.autopilot.trajectory import StraightLine, TrajectorySetpoint
from harness.dynamics.state import IDLE_COMMAND

NAN = math.nan
ARM = [1.0] + [NAN] * 6
POS_MASK = 8 | 16 | 32 | 64 | 128 | 256 | 2048


class Sim(CommanderSim):
    def tick(self, seconds: float = DT, each=None) -> None:
        for _ in range(max(1, round(seconds / DT))):
            self.step(each)
        self.state = self.fdm.state()

    @property
    def pos(self):
        return tuple(self.state.pos_ned_m.tolist())

    def take_off(self):
        assert self.cmd(400, ARM) == 0
        assert self.cmd(22, [NAN] * 7) == 0
        self.tick(6.0)
        assert self.c.mode is FlightMode.HOLD


def target(x, y, z, mask=POS_MASK, frame=1, yaw=0.0, vx=0.0, vy=0.0, vz=0.0, glob=False):
    return PositionTarget(frame, mask, x, y, z, vx, vy, vz, 0, 0, 0, yaw, 0.0, is_global=glob)


def test_constrain_xy_keeps_the_position_term_first():
    assert constrain_xy((1.0, 0.0), (0.0, 1.0), 5.0) == (1.0, 1.0)
    assert constrain_xy((6.0, 8.0), (3.0, 0.0), 5.0) == pytest.approx((3.0, 4.0))
    v = constrain_xy((3.0, 0.0), (0.0, 10.0), 5.0)
    assert v[0] == pytest.approx(3.0) and math.hypot(*v) == pytest.approx(5.0)


def test_straight_line_jerk_limit_reaches_cruise_without_overshoot():
    line = StraightLine()
    line.reset((0.0, 0.0, 0.0))
    speeds, accs = [], []
    for _ in range(36 * 30):
        sp = line.step(DT, (40.0, 0.0, 0.0), 5.0, 3.0, 1.5, 3.0, 3.0, jerk=4.0)
        speeds.append(sp.vel_ned_mps[0])
        accs.append(sp.acc_ned_mps2[0] if math.isfinite(sp.acc_ned_mps2[0]) else 0.0)
        if line.arrived:
            break
    jerks = [abs(b - a) / DT for a, b in itertools.pairwise(accs[:-1])]
    assert line.arrived and max(speeds) <= 5.0 + 1e-9 and max(jerks) <= 4.0 * 1.01


def test_straight_line_brakes_onto_the_target_within_its_limits():
    line = StraightLine()
    line.reset((0.0, 0.0, 0.0))
    speeds, accels, last_v = [], [], 0.0
    for _ in range(36 * 20):
        sp = line.step(DT, (30.0, 0.0, -5.0), 5.0, 3.0, 1.5, 3.0, 3.0)
        v = math.hypot(*sp.vel_ned_mps[:2])
        speeds.append(v)
        accels.append(abs(v - last_v) / DT)
        last_v = v
        if line.arrived:
            break
    assert line.arrived and sp.pos_ned_m == (30.0, 0.0, -5.0)
    assert max(speeds) <= 5.0 + 1e-9 and max(accels[:-1]) <= 3.0 * 1.01
    assert accels[-1] <= 2 * 3.0 * 1.01  # the last step stops from at most 2 a dt


def test_hold_after_takeoff_within_20_cm_and_hover_estimate():
    s = Sim()
    s.take_off()
    errors = []
    s.tick(10.0, each=lambda s: errors.append(math.dist(s.pos, (0.0, 0.0, -2.5))))
    assert max(errors[36 * 3 :]) < 0.2
    assert abs(s.c.hover_thrust_estimate - 0.627) < 0.03


def test_idle_on_the_ground_until_a_climb_is_asked():
    s = Sim()
    assert s.cmd(400, ARM) == 0  # armed in HOLD on the ground: the take-off gate idles
    s.tick(1.0)
    assert s.c.inner_loop_command(s.now, s.state) is IDLE_COMMAND
    assert s.c.landed and abs(s.pos[2]) < 0.01


def test_offboard_position_targets_and_body_velocity():
    s = Sim()
    assert s.c.handle_position_target(s.now, target(0.0, 0.0, -3.0))
    assert s.cmd(400, ARM) == 0
    assert s.cmd(176, [1 | 128 | 32, 6, 0, NAN, NAN, NAN, NAN]) == 0
    goal = [(0.0, 0.0, -3.0, 0.0)]

    def feed(s):
        n, e, d, yaw = goal[0]
        assert s.c.handle_position_target(s.now, target(n, e, d, yaw=yaw))

    s.tick(8.0, each=feed)
    assert math.dist(s.pos, (0.0, 0.0, -3.0)) < 0.2
    goal[0] = (6.0, -4.0, -4.0, math.pi / 2)
    s.tick(12.0, each=feed)
    assert math.dist(s.pos, goal[0][:3]) < 0.5
    assert abs(s.state.euler_rad[2] - math.pi / 2) < 0.05
    # forward at 1 m/s in the body frame (facing east): flies east
    vel_mask = 1 | 2 | 4 | 64 | 128 | 256 | 1024 | 2048

    def fly_body(s):
        s.c.handle_position_target(s.now, target(0, 0, 0, mask=vel_mask, frame=8, vx=1.0))

    s.tick(4.0, each=fly_body)
    vn, ve, _ = s.state.vel_ned_mps
    assert abs(ve - 1.0) < 0.15 and abs(vn) < 0.15
    # the stream stops: COM_OF_LOSS_T later the failsafe holds (COM_OBL_RC_ACT 0 -> HOLD)
    s.tick(1.2)
    assert s.c.mode is FlightMode.HOLD and s.c.failsafe


def test_goto_orbit_and_return_land_at_home():
    s = Sim(RTL_RETURN_ALT=8.0, RTL_DESCEND_ALT=4.0)
    s.take_off()
    st = s.state
    lat, lon = local_to_global(30.0, -20.0, st.lat_deg, st.lon_deg, *s.pos[:2], st.alt_msl_m)
    home_alt = s.c.home_geo[2]
    assert s.cmd(192, [-1, 1, 0, NAN, lat, lon, home_alt + 6.0]) == 0  # DO_REPOSITION
    s.tick(25.0)
    assert math.dist(s.pos, (30.0, -20.0, s.c.home_ned_m[2] - 6.0)) < 0.5
    assert s.cmd(34, [5.0, 2.0, 0, NAN, NAN, NAN, NAN]) == 0  # orbit around here
    assert s.c.mode is FlightMode.ORBIT
    radii = []

    def radius(s):
        cn, ce = s.c.task.center
        radii.append(math.hypot(s.pos[0] - cn, s.pos[1] - ce))

    s.tick(30.0, each=radius)
    assert max(abs(r - 5.0) for r in radii[-36 * 15 :]) < 0.2
    assert s.cmd(20, [NAN] * 7) == 0  # RTL
    states = set()
    s.tick(60.0, each=lambda s: states.add(s.c.landed_state))
    assert not s.c.armed and s.c.landed
    assert math.dist(s.pos[:2], s.c.home_ned_m[:2]) < 1.0
    assert {2, 4, 1} <= states  # in air, landing, on ground


def test_px4_reading_of_frames_masks_and_bad_targets():
    s = Sim()
    st, home = s.state, (0.0, 0.0, 0.0)
    sp, why = to_local(target(1.0, 2.0, -3.0), st, home, 50.0, 50.0)
    assert why is None and sp.pos_ned_m == (1.0, 2.0, -3.0) and math.isnan(sp.vel_ned_mps[0])
    for bad, reason in [
        (target(NAN, 2.0, -3.0), "invalid"),  # north without east
        (target(math.inf, math.inf, -3.0), "invalid"),  # no horizontal setpoint at all
        (target(1.0, 2.0, -3.0, frame=7), "frame 7 unsupported"),
        (target(1, 2, 3, mask=1 | 2 | 4 | 8 | 16 | 32 | 512), "force not supported"),
        (target(91.0, 0.0, 10.0, frame=5, glob=True), "invalid position"),
        (target(52.0, 13.0, 10.0, frame=3, glob=True), "frame 3 unsupported"),
    ]:
        sp, why = to_local(bad, st, home, 50.0, 50.0)
        assert sp is None and reason in why, (bad, why)
    # relative-altitude global target: 3 m above home at the current lat/lon
    here = target(st.lat_deg, st.lon_deg, 3.0, frame=6, glob=True)
    sp, why = to_local(here, st, home, 50.0, 50.0)
    expected_z = float(st.pos_ned_m[2]) + st.alt_msl_m - 53.0
    assert why is None and sp.pos_ned_m[2] == pytest.approx(expected_z, abs=1e-9)
    assert sp.pos_ned_m[:2] == pytest.approx(tuple(st.pos_ned_m[:2]), abs=1e-6)
    # the commander counts what it drops and never flies it
    assert not s.c.handle_position_target(s.now, target(NAN, 0.0, -3.0))
    assert s.c.stats.extra["position_targets_rejected"] == 1
    assert any("invalid" in t for _, t in s.c.pop_statustexts())


def test_geofence_refuses_far_targets_and_reposition():
    s = Sim(GF_MAX_HOR_DIST=50.0)
    assert not s.c.handle_position_target(s.now, target(80.0, 0.0, -3.0))
    s.take_off()
    st = s.state
    lat, lon = local_to_global(80.0, 0.0, st.lat_deg, st.lon_deg, *s.pos[:2], st.alt_msl_m)
    assert s.cmd(192, [-1, 1, 0, NAN, lat, lon, NAN]) == 0  # accepted, as PX4's commander
    assert any("outside geofence" in t for _, t in s.c.pop_statustexts())
    s.tick(5.0)
    assert math.hypot(*s.pos[:2]) < 0.5  # held where it was


def test_commands_refused_as_px4_refuses_them():
    s = Sim()
    assert s.cmd(192, [-1, 0, 0, NAN, NAN, NAN, NAN]) == 3  # no CHANGE_MODE flag: UNSUPPORTED
    assert s.cmd(34, [5.0, 1.0, 0, NAN, NAN, NAN, NAN]) == 1  # orbit on the ground
    assert s.cmd(179, [0, 0, 0, 0, NAN, NAN, NAN]) == 2  # set home without a position
    assert s.cmd(20, [NAN] * 7) == 0 and s.c.mode is FlightMode.RTL
    assert s.cmd(400, ARM) == 1  # not armable in RTL (MAVSDK switches to HOLD first)
    st = s.state
    lat, lon = local_to_global(10.0, 0.0, st.lat_deg, st.lon_deg, 0.0, 0.0, st.alt_msl_m)
    assert s.cmd(179, [0, 0, 0, 0, lat, lon, 60.0]) == 0
    assert s.c.home_geo == (lat, lon, 60.0)
    n, e = global_to_local(lat, lon, st.lat_deg, st.lon_deg, 0.0, 0.0, st.alt_msl_m)
    assert s.c.home_ned_m[:2] == pytest.approx((n, e), abs=1e-6)
    assert n == pytest.approx(10.0, abs=1e-3)


def test_trajectory_setpoint_validity_is_pxs_input_check():
    assert TrajectorySetpoint((0, 0, 0)).valid()
    assert TrajectorySetpoint(vel_ned_mps=(1, 0, 0)).valid()
    assert not TrajectorySetpoint((0, NAN, 0)).valid()
    assert not TrajectorySetpoint((NAN, NAN, 0)).valid()
