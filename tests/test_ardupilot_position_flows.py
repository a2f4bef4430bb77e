"""ArduPilot flavour, position-controlled flows end to end (issue 19, item 4): a pymavlink ground
station (tests/navpeer.py) flies ``sitl vehicle --flavor ardupilot`` in lockstep and checks what
ArduCopter SITL answers: NAV_TAKEOFF refused (FAILED) unless armed in a take-off mode, GUIDED
position / velocity / global targets, GUID_TIMEOUT, DO_REPOSITION (COMMAND_INT only), LOITER,
BRAKE, RTL (RTL_ALT, land, disarm) and ArduCopter's mode numbers in HEARTBEAT."""

from __future__ import annotations

import math

from navpeer import FRAME_GLOBAL_REL, MASK_VELOCITY, NavPeer

GUIDED, LOITER, RTL, LAND, BRAKE, STABILIZE = 4, 5, 6, 9, 17, 0
FAILED, ACCEPTED, DENIED, UNSUPPORTED = 4, 0, 2, 3
ON_GROUND, LANDING = 1, 4
#: what a GCS asks an ArduCopter for (it streams nothing unasked): the lockstep clock every tick
STREAMS = {32: 1, 33: 100_000, 245: 200_000, 242: 1_000_000, 87: 100_000}


def _mode(p: NavPeer, number: int) -> None:
    p.command(176, 1, number)


def test_guided_takeoff_targets_reposition_loiter_brake_and_rtl():
    p = NavPeer()
    p.start(160, "--flavor", "ardupilot", "--no-default-link",
            "--param", "RTL_ALT=800", "--param", "RTL_LOIT_TIME=1000")  # fmt: skip
    try:
        p.wait("HEARTBEAT", 20)
        for mid, us in STREAMS.items():
            p.send(p.mav.command_long_encode(1, 1, 511, 0, mid, us, 0, 0, 0, 0, 0))
        assert p.run_until(lambda p: "HOME_POSITION" in p.last and p.mode is not None, 3)
        assert p.mode == STABILIZE
        # take-off refused: not armed, then armed but not in a take-off mode
        p.command(22, 0, 0, 0, 0, 0, 0, 5.0)
        assert p.new_ack(22) == FAILED
        _mode(p, GUIDED)
        p.run_until(lambda p: p.t_s > 2.5, 3)  # PreArm: EKF settling (SIM_PREARM_S 2 s)
        p.command(400, 1)
        assert p.run_until(lambda p: p.armed, 1) and p.mode == GUIDED
        # a target on the ground does not lift off in GUIDED (only the take-off does)
        p.setpoint = lambda p, m: p.local_target(0.0, 0.0, -3.0)
        p.run_until(lambda p: False, 1)
        assert abs(p.pos[2]) < 0.05
        p.command(22, 0, 0, 0, 0, 0, 0, 5.0)
        p.setpoint = None
        n_modes = len(p.modes)
        assert p.new_ack(22) == ACCEPTED
        assert p.run_until(lambda p: p.pos[2] < -4.9, 15)
        p.run_until(lambda p: False, 5)
        assert math.dist(p.pos, (0, 0, -5)) < 0.2 and p.mode == GUIDED  # holds the take-off
        assert len(p.modes) == n_modes  # the take-off flies inside GUIDED
        # GUIDED position target: arrival within 0.5 m
        p.setpoint = lambda p, m: p.local_target(10.0, 0.0, -5.0)
        assert p.run_until(lambda p: math.dist(p.pos, (10, 0, -5)) < 0.5, 20)
        # velocity target, then silence: GUID_TIMEOUT (3 s) later the vehicle stops
        p.setpoint = lambda p, m: p.local_target(0, 0, 0, vy=1.0, mask=MASK_VELOCITY)
        p.run_until(lambda p: False, 4)
        assert abs(p.last["LOCAL_POSITION_NED"].vy - 1.0) < 0.15
        p.setpoint = None
        p.run_until(lambda p: False, 8)  # (and the velocity integrator's drag share decays)
        v = p.last["LOCAL_POSITION_NED"]
        assert math.hypot(v.vx, v.vy) < 0.15 and p.mode == GUIDED
        # global target, altitude above home
        lat, lon = p.global_of(0.0, 10.0)
        p.setpoint = lambda p, m: p.global_target(lat, lon, 6.0, frame=FRAME_GLOBAL_REL)
        assert p.run_until(lambda p: math.dist(p.pos, (0, 10, -6)) < 0.5, 20)
        p.setpoint = None
        # DO_REPOSITION: COMMAND_LONG unsupported, COMMAND_INT flies there (relative altitude)
        lat, lon = p.global_of(-10.0, 10.0)
        p.command(192, -1, 1, 0, 0, lat, lon, 4.0)
        x, y = round(lat * 1e7), round(lon * 1e7)
        p.command_int(192, FRAME_GLOBAL_REL, -1, 1, 0, 0, x, y, 4.0)
        assert p.run_until(lambda p: math.dist(p.pos, (-10, 10, -4)) < 0.5, 25)
        assert [r for _, c, r in p.acks if c == 192][-2:] == [UNSUPPORTED, ACCEPTED]
        p.run_until(lambda p: False, 5)
        assert math.dist(p.pos, (-10, 10, -4)) < 0.2
        # LOITER and BRAKE hold where they are
        for number in (LOITER, BRAKE):
            _mode(p, number)
            assert p.run_until(lambda p, n=number: p.mode == n, 2)
            here = p.pos
            p.run_until(lambda p: False, 4)
            assert math.dist(p.pos, here) < 0.3
        # RTL: climb to RTL_ALT (8 m), home, loiter 1 s, land, disarm
        p.command(20)
        assert p.run_until(lambda p: p.mode == RTL, 2)
        top = []
        assert p.run_until(lambda p: top.append(-p.pos[2]) or not p.armed, 80)
        p.run_until(lambda p: False, 1.5)
        assert abs(max(top) - 8.0) < 0.5 and math.hypot(*p.pos[:2]) < 1.0
        assert [s for _, s in p.landed_states][-2:] == [LANDING, ON_GROUND]
        # the commands ArduCopter refuses
        p.command(34, 5, 1)  # DO_ORBIT: no such thing in Copter
        p.command(178, 1, -1)  # DO_CHANGE_SPEED without a speed
        assert p.new_ack(178) == FAILED and p.ack(34) == UNSUPPORTED
    finally:
        err = p.stop()
    assert "Traceback" not in err
