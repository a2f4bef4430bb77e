"""What real autopilot firmware refuses or dies on, our vehicle refuses too.

Real firmware is the reference: each rule runs on ``sitl vehicle`` always and, marked
``firmware``, on the real binary where ``SMP_SITL_ARDUCOPTER`` / ``SMP_SITL_PX4_DIR`` point at one
(harness/runner/firmware.py; skipped with that reason elsewhere). The firmware's answer may be
harsher than ours (ArduCopter SITL aborts the whole process on a NaN it computes on), never
more lenient.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from firmware_targets import connect_tcp, start_arducopter, start_px4_sih
from pymavlink import mavutil
from test_ardupilot_vehicle import free_tcp_port

REPO = Path(__file__).resolve().parents[1]
mav = mavutil.mavlink
NAN = math.nan


@dataclass
class Target:
    name: str
    conn: object
    alive: Callable[[], bool]
    output: Callable[[], str]
    texts: list[str] = field(default_factory=list)
    _last_hb: float = -1e9

    def wait(self, mtype: str, cond=lambda m: True, timeout_s: float = 10.0):
        """The first ``mtype`` meeting ``cond`` within ``timeout_s`` (None if the process died
        or none came); every STATUSTEXT on the way is kept in ``texts``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            now = time.monotonic()
            if now - self._last_hb >= 1.0:  # a GCS heartbeat: ArduPilot sends its STATUSTEXTs
                self._last_hb = now  # only on channels that have seen MAVLink
                self.conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            m = self.conn.recv_match(blocking=True, timeout=0.2)
            if m is None:
                if not self.alive():
                    return None
                continue
            if m.get_type() == "STATUSTEXT":
                self.texts.append(m.text)
            if m.get_type() == mtype and cond(m):
                return m
        return None

    def autopilot_heartbeat(self, timeout_s: float = 30.0):
        hb = self.wait(
            "HEARTBEAT", lambda m: m.get_srcComponent() == 1 and m.autopilot != 8, timeout_s
        )
        assert hb is not None, f"{self.name}: no autopilot HEARTBEAT\n{self.output()[-2000:]}"
        return hb

    def command(self, cmd: int, *p: float, timeout_s: float = 5.0):
        """COMMAND_LONG to 1/1 with exactly these seven params; its ACK, or None."""
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
        return self.wait("COMMAND_ACK", lambda m: m.command == cmd, timeout_s)


def _our_vehicle(flavor: str, tmp_path: Path):
    port = free_tcp_port()
    log = open(tmp_path / "vehicle.out", "wb")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(
        [sys.executable, "-m", "harness.cli", "vehicle", "--flavor", flavor,
         "--no-default-link", "--mavlink", f"tcpin://127.0.0.1:{port}", "--noise-free"],
        cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip

    def alive() -> bool:
        return proc.poll() is None

    conn = connect_tcp(port, alive)
    try:
        yield Target(f"sitl vehicle --flavor {flavor}", conn, alive,
                     lambda: (tmp_path / "vehicle.out").read_text(errors="replace"))  # fmt: skip
    finally:
        conn.close()
        proc.terminate()
        proc.wait(10)
        log.close()


def _firmware_target(name: str, fw, conn):
    try:
        yield Target(name, conn, fw.alive, fw.output)
    finally:
        conn.close()
        fw.stop()


@pytest.fixture(params=["ours", pytest.param("arducopter", marks=pytest.mark.firmware)])
def ardupilot(request, tmp_path):
    """An ArduCopter-flavoured target: our vehicle, or real ArduCopter SITL."""
    if request.param == "ours":
        yield from _our_vehicle("ardupilot", tmp_path)
        return
    fw, port = start_arducopter(tmp_path, speedup=5.0)
    yield from _firmware_target("ArduCopter SITL", fw, connect_tcp(port, fw.alive))


def test_nan_in_command_params_is_never_accepted(ardupilot):
    """An arm with NaN in params 2-7 (what MAVSDK sends PX4) is accepted by neither: ArduCopter
    SITL aborts ("Floating point exception"), our vehicle refuses it with DENIED and says why."""
    t = ardupilot
    t.autopilot_heartbeat()
    _wait_armable(t)  # before that, "Arm: System not initialised" answers first
    ack = t.command(400, 1, NAN, NAN, NAN, NAN, NAN, NAN)
    time.sleep(0.5)
    assert ack is None or ack.result != mav.MAV_RESULT_ACCEPTED
    if t.name.startswith("sitl"):
        assert ack is not None and ack.result == mav.MAV_RESULT_DENIED
        assert any("not finite" in x for x in t.texts), t.texts
        assert t.alive()
    else:  # the firmware: it either died on it or refused it, never armed
        died = not t.alive()
        assert died or ack is not None, t.output()[-2000:]
        if died:
            assert "Floating point exception" in t.output()


def _wait_armable(t: Target) -> None:
    """Until the vehicle's estimator is up: ArduCopter SITL says "EKF3 IMU0 is using GPS"
    (~40 s of sim time after boot), our vehicle's pre-arm check clears after SIM_PREARM_S."""
    if t.name.startswith("sitl"):
        time.sleep(2.5)
        return
    ok = t.wait("STATUSTEXT", lambda m: "is using GPS" in m.text, timeout_s=120.0)
    assert ok is not None, f"{t.name} never used GPS: {t.texts[-5:]}"
    time.sleep(2.0)


def test_zeros_in_unused_params_reach_the_arming_checks(ardupilot):
    """The same arm with 0 in params 2-7 (what MAVProxy sends) is processed: right after boot
    the estimator is not ready, so arming is refused (FAILED) with the reason in a STATUSTEXT
    ("Arm: ..." / "PreArm: ..."), and the autopilot lives on."""
    t = ardupilot
    t.autopilot_heartbeat()
    ack = t.command(400, 1, 0, 0, 0, 0, 0, 0)
    assert ack is not None, f"{t.name}: no COMMAND_ACK\n{t.output()[-2000:]}"
    assert ack.result == mav.MAV_RESULT_FAILED
    # ArduCopter says "Arm: System not initialised" first, then "PreArm: ..." reasons
    t.wait("STATUSTEXT", lambda m: m.text.startswith(("PreArm", "Arm:")), 3.0)
    assert any(x.startswith(("PreArm", "Arm:")) for x in t.texts), t.texts
    assert t.alive()


def _arm_guided_nogps(t: Target, timeout_s: float = 90.0) -> None:
    """GUID_OPTIONS 8 (thrust is thrust), GUIDED_NOGPS, arm once the pre-arm checks pass."""
    t.conn.mav.param_set_send(1, 1, b"GUID_OPTIONS", 8.0, mav.MAV_PARAM_TYPE_INT32)
    assert t.wait("PARAM_VALUE", lambda m: m.param_id == "GUID_OPTIONS" and m.param_value == 8)
    ack = t.command(176, 1, 20, 0, 0, 0, 0, 0)
    assert ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ack = t.command(400, 1, 0, 0, 0, 0, 0, 0)
        if ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED:
            return
        time.sleep(1.0)
    raise AssertionError(f"{t.name} never armed: {t.texts[-5:]}")


def _roll_after_setpoints(t: Target, quat, seconds: float) -> float:
    """Stream SET_ATTITUDE_TARGET(quat, thrust 0.66: a slow climb) at 20 Hz; the largest |roll|
    seen [deg]."""
    t.conn.mav.command_long_send(1, 1, 511, 0, 30, 50_000, 0, 0, 0, 0, 0)  # ATTITUDE at 20 Hz
    worst = 0.0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        t.conn.mav.set_attitude_target_send(0, 1, 1, 0x07, quat, 0, 0, 0, 0.66)
        m = t.wait("ATTITUDE", timeout_s=0.05)
        if m is not None:
            worst = max(worst, abs(math.degrees(m.roll)))
    return worst


def test_non_unit_quaternion_is_refused():
    """ArduCopter drops a SET_ATTITUDE_TARGET whose quaternion is more than 1e-3 from unit length
    (Quaternion::is_unit_length; GUIDED re-initialises instead): our ArduPilot flavour flies the
    same 10 deg roll command when it is unit length and ignores it at |q| = 1.01 (no setpoint
    taken: it stays on the ground, level)."""
    import tempfile

    roll = math.radians(10.0)
    q_unit = (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)
    q_long = tuple(1.01 * c for c in q_unit)
    with tempfile.TemporaryDirectory() as tmp:
        gen = _our_vehicle("ardupilot", Path(tmp))
        t = next(gen)
        try:
            t.autopilot_heartbeat()
            t.wait("STATUSTEXT", timeout_s=2.5)  # SIM_PREARM_S: 2 s of EKF settling
            _arm_guided_nogps(t)
            refused = _roll_after_setpoints(t, q_long, 1.5)
            flown = _roll_after_setpoints(t, q_unit, 1.5)
        finally:
            gen.close()
    assert refused < 2.0 and flown > 5.0, (refused, flown)


# ---------------------------------------------------------------- PX4
@pytest.fixture(params=["ours", pytest.param("px4", marks=pytest.mark.firmware)])
def px4(request, tmp_path):
    """A PX4-flavoured target: our vehicle (tcpin), or real PX4 SITL with SIH (udp 14540)."""
    if request.param == "ours":
        yield from _our_vehicle("px4", tmp_path)
        return
    fw = start_px4_sih(tmp_path)
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:14540", source_system=255)
    yield from _firmware_target("PX4 SITL (SIH)", fw, conn)


def test_offboard_without_a_setpoint_stream_is_refused(px4):
    """Armed (in HOLD), a switch to OFFBOARD with no setpoint stream is refused: the vehicle
    stays out of OFFBOARD and the last COMMAND_ACK is not ACCEPTED (real PX4 answers
    TEMPORARILY_REJECTED). fly's order: arm, stream setpoints, then OFFBOARD. (Disarmed, this
    PX4 accepts OFFBOARD and refuses the arm instead; our vehicle refuses the switch.)"""
    t = px4
    t.autopilot_heartbeat()
    deadline = time.monotonic() + 30.0  # real PX4 is armable ~6 s after boot
    while True:
        ack = t.command(400, 1, 0, 0, 0, 0, 0, 0)
        if ack is not None and ack.result == mav.MAV_RESULT_ACCEPTED:
            break
        assert time.monotonic() < deadline, f"{t.name} never armed: {t.texts[-5:]}"
        time.sleep(1.0)
    t.conn.mav.command_long_send(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
    acks = []
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        m = t.wait("COMMAND_ACK", lambda m: m.command == 176, timeout_s=end - time.monotonic())
        if m is not None:
            acks.append(m.result)
    assert acks and acks[-1] != mav.MAV_RESULT_ACCEPTED, acks
    hb = t.autopilot_heartbeat()
    assert (hb.custom_mode >> 16) & 0xFF != 6  # not OFFBOARD
    assert hb.base_mode & 128  # still armed, in its own mode
    t.command(400, 0, 0, 0, 0, 0, 0, 0)  # disarm on the ground
