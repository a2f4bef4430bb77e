"""PX4 flavour, position-controlled flows end to end (issue 19, item 3): a pymavlink ground
station (tests/navpeer.py) flies a real ``sitl vehicle`` in lockstep over UDP and reads what PX4
SITL would send: COMMAND_ACK results, HEARTBEAT custom modes per sub mode, EXTENDED_SYS_STATE
landed states, HOME_POSITION, POSITION_TARGET_*, ORBIT_EXECUTION_STATUS, STATUSTEXT."""

from __future__ import annotations

import math

from navpeer import (
    FRAME_BODY_NED,
    FRAME_GLOBAL_REL,
    INT32_MAX,
    MASK_VELOCITY,
    NAN,
    PX4_HOLD,
    PX4_LAND,
    PX4_OFFBOARD,
    PX4_ORBIT,
    PX4_RTL,
    PX4_TAKEOFF,
    NavPeer,
)

ARM = (400, 1, NAN, NAN, NAN, NAN, NAN, NAN)
OFFBOARD = (176, 1 | 128 | 32, 6, 0)
ON_GROUND, IN_AIR, TAKEOFF, LANDING = 1, 2, 3, 4


def _quiet(p: NavPeer) -> None:
    """The every-tick streams a GCS does not need (keeps the Python client fast)."""
    for mid in (105, 30):  # HIGHRES_IMU, ATTITUDE
        p.command(511, mid, -1)


def test_offboard_position_velocity_global_bad_input_and_loss():
    p = NavPeer()
    p.start(80)
    try:
        p.wait("HEARTBEAT", 20)
        _quiet(p)
        goal = {"sp": p.local_target(0.0, 0.0, -3.0)}
        p.setpoint = lambda p, m: goal["sp"]
        p.run_until(lambda p: p.t_s > 0.5, 2)
        assert p.last["EXTENDED_SYS_STATE"].landed_state == ON_GROUND
        p.command(*ARM)
        p.command(*OFFBOARD)
        assert p.run_until(lambda p: p.mode == PX4_OFFBOARD and p.armed, 3)
        assert p.ack(400) == 0 and p.ack(176) == 0
        # hover at 3 m: position error <= 0.2 m over the last 3 s of an 8 s hold
        errors = []
        p.run_until(lambda p: errors.append(math.dist(p.pos, (0, 0, -3))) and False, 8)
        assert max(errors[-3 * 36 :]) <= 0.2, max(errors[-3 * 36 :])
        tgt = p.last["POSITION_TARGET_LOCAL_NED"]
        assert (tgt.x, tgt.y, tgt.z) == (0.0, 0.0, -3.0) and tgt.coordinate_frame == 1
        # a waypoint with a yaw: arrival within 0.5 m
        goal["sp"] = p.local_target(6.0, 4.0, -4.0, yaw=math.pi / 2)
        assert p.run_until(lambda p: math.dist(p.pos, (6, 4, -4)) < 0.5, 15)
        p.run_until(lambda p: False, 3)
        assert math.dist(p.pos, (6, 4, -4)) < 0.2
        # velocity NED, then velocity in the body frame (facing east: forward = east)
        goal["sp"] = p.local_target(0, 0, 0, vx=1.0, mask=MASK_VELOCITY, yaw=math.pi / 2)
        p.run_until(lambda p: False, 4)
        v = p.last["LOCAL_POSITION_NED"]
        assert abs(v.vx - 1.0) < 0.15 and abs(v.vy) < 0.15 and abs(v.vz) < 0.15
        goal["sp"] = p.local_target(
            0, 0, 0, vx=1.0, mask=MASK_VELOCITY, frame=FRAME_BODY_NED, yaw=math.pi / 2
        )
        p.run_until(lambda p: False, 4)
        v = p.last["LOCAL_POSITION_NED"]
        assert abs(v.vy - 1.0) < 0.15 and abs(v.vx) < 0.15
        # a global target, altitude relative to home: 5 m above home, 3 m north of home
        lat, lon = p.global_of(3.0, 0.0)
        goal["sp"] = p.global_target(lat, lon, 5.0, frame=FRAME_GLOBAL_REL)
        assert p.run_until(lambda p: math.dist(p.pos, (3, 0, -5)) < 0.5, 15)
        # (the velocity flights left drag in the velocity integrator: MPC_XY_VEL_P_ACC /
        # MPC_XY_VEL_I_ACC = 4.5 s to work it off, as on PX4)
        p.run_until(lambda p: False, 10)
        assert math.dist(p.pos, (3, 0, -5)) < 0.2
        # bad input is dropped and explained, the vehicle keeps the last good target
        before = p.pos
        for bad in (
            p.local_target(NAN, 0.0, -3.0),  # north without east
            p.local_target(1e3, 1e3, -3.0, frame=20),  # MAV_FRAME_LOCAL_FRD: unsupported
            p.local_target(0, 0, 0, mask=1 | 2 | 4 | 8 | 16 | 32 | 512),  # force
        ):
            goal["sp"] = bad
            p.run_until(lambda p: False, 0.5)
        assert math.dist(p.pos, before) < 0.3
        texts = " | ".join(t for _, t in p.texts)
        assert "Position target invalid: an axis without setpoint" in texts
        assert "Position target: frame 20 unsupported" in texts
        assert "Position target: force not supported" in texts
        assert p.mode == PX4_HOLD  # 1.5 s of bad targets: the offboard signal was lost
        # offboard loss (COM_OBL_RC_ACT 0, no RC: HOLD), then land and disarm
        p.setpoint = None
        p.command(21)
        assert p.run_until(lambda p: not p.armed, 20)
        p.run_until(lambda p: False, 0.5)
        assert p.ack(21) == 0 and PX4_LAND in [m for _, m in p.modes]
        states = [s for _, s in p.landed_states]
        assert states[-2:] == [LANDING, ON_GROUND]
    finally:
        err = p.stop()
    assert "Traceback" not in err


def test_takeoff_goto_speed_orbit_and_return_to_launch():
    p = NavPeer()
    p.start(200, "--param", "RTL_RETURN_ALT=8", "--param", "RTL_DESCEND_ALT=4")
    try:
        p.wait("HEARTBEAT", 20)
        _quiet(p)
        p.run_until(lambda p: "HOME_POSITION" in p.last and "GLOBAL_POSITION_INT" in p.last, 5)
        home = p.last["HOME_POSITION"]
        home_alt = home.altitude * 1e-3
        # take-off to MIS_TAKEOFF_ALT (2.5 m), then AUTO.LOITER there
        p.command(*ARM)
        p.command(22, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
        assert p.run_until(lambda p: p.mode == PX4_TAKEOFF, 2)
        assert p.run_until(lambda p: p.mode == PX4_HOLD, 15)
        assert TAKEOFF in [s for _, s in p.landed_states]
        errors = []
        p.run_until(lambda p: errors.append(math.dist(p.pos, (0, 0, -2.5))) and False, 6)
        assert max(errors[-3 * 36 :]) <= 0.2
        # goto (what MAVSDK's goto_location sends: COMMAND_INT DO_REPOSITION, CHANGE_MODE)
        lat, lon = p.global_of(30.0, -20.0)
        x, y = round(lat * 1e7), round(lon * 1e7)
        p.command_int(192, 6, 0, 1, 0, NAN, x, y, home_alt + 6.0)  # frame ignored, as PX4
        assert p.run_until(lambda p: math.dist(p.pos, (30, -20, -6)) < 0.5, 40)
        assert p.ack(192) == 0
        g = p.last["POSITION_TARGET_GLOBAL_INT"]
        assert abs(g.lat_int - x) <= 2 and abs(g.lon_int - y) <= 2
        p.command_int(192, 6, 0, 0, 0, NAN, x, y, home_alt)  # no CHANGE_MODE flag
        # DO_CHANGE_SPEED 2 m/s, then go back over home: the cruise stays at 2 m/s
        p.command(178, 1, 2.0, -1, 0)
        p.run_until(lambda p: False, 0.2)
        assert p.ack(192) == 3 and p.ack(178) == 0
        p.command_int(192, 6, -1, 1, 0, NAN, INT32_MAX, INT32_MAX, home_alt + 6.0)
        p.run_until(lambda p: False, 0.3)
        lat, lon = p.global_of(0.0, 0.0)
        p.command_int(192, 6, -1, 1, 0, NAN, round(lat * 1e7), round(lon * 1e7), home_alt + 6)
        speeds = []

        def home_at_2_mps(p):
            v = p.last["LOCAL_POSITION_NED"]
            speeds.append(math.hypot(v.vx, v.vy))
            return math.dist(p.pos, (0, 0, -6)) < 0.5

        done = p.run_until(home_at_2_mps, 40)
        assert done and 1.8 < max(speeds) < 2.3
        # orbit: 5 m radius around here at 2 m/s, front to the centre
        p.command(34, 5.0, 2.0, 0, NAN, NAN, NAN, NAN)
        assert p.run_until(lambda p: p.mode == PX4_ORBIT, 2)
        assert p.run_until(lambda p: "ORBIT_EXECUTION_STATUS" in p.last, 2)
        o = p.last["ORBIT_EXECUTION_STATUS"]
        assert o.radius == 5.0 and o.frame == 0 and abs(o.z - (home_alt + 6.0)) < 0.6
        cn, ce = p.local_of(o.x * 1e-7, o.y * 1e-7)
        radii = []
        p.run_until(lambda p: radii.append(math.hypot(p.pos[0] - cn, p.pos[1] - ce)) and False, 25)
        assert max(abs(r - 5.0) for r in radii[-15 * 36 :]) < 0.3
        # return: climb to RTL_RETURN_ALT, fly home, descend, land, disarm
        p.command(20)
        assert p.run_until(lambda p: p.mode == PX4_RTL, 2)
        assert p.run_until(lambda p: not p.armed, 90)
        p.run_until(lambda p: False, 0.5)
        assert math.hypot(*p.pos[:2]) < 1.0
        states = [s for _, s in p.landed_states]
        assert states[-2:] == [LANDING, ON_GROUND]
        texts = [t for _, t in p.texts]
        assert "Takeoff complete" in texts and "Returning to launch" in texts
    finally:
        err = p.stop()
    assert "Traceback" not in err
