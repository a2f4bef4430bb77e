"""Link-layer tests over real UDP against a small scripted autopilot (real pymavlink messages).

The scripted autopilot (:class:`ScriptedAutopilot`) is not the simulated vehicle: it is a minimal
PX4-speaking peer with a vertical point mass, enough to drive the session's state machine in
lockstep (it waits for the SET_ATTITUDE_TARGET answering each LOCAL_POSITION_NED).
"""

from __future__ import annotations

import io
import math
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

import itertools

from pymavlink import mavutil

from controllers.link.commands import CommandManager, CommandState
from controllers.link.flavor import CommandSpec, Px4Flavor
from controllers.link.safety import SafetyLimits
from controllers.link.session import Session, SessionConfig, run_session
from controllers.link.urls import UrlError, parse_url
from controllers.policies.pid import PidConfig, PidPolicy
from link_protocol.modes import px4_custom_mode
from link_protocol.signing_keys import SigningKeyError, parse_signing_key

ml = mavutil.mavlink
REPO = Path(__file__).resolve().parents[1]
HOLD = px4_custom_mode(4, 3)
LAND = px4_custom_mode(4, 6)
OFFBOARD = px4_custom_mode(6)
G = 9.80665


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ScriptedAutopilot(threading.Thread):
    """PX4-like peer: HEARTBEAT/SYS_STATUS/EXTENDED_SYS_STATE/ATTITUDE_QUATERNION/HIGHRES_IMU/
    LOCAL_POSITION_NED bursts at 36 Hz of its own time, commands answered in the next burst,
    lockstep after the first setpoint. Records everything it receives with its tick time."""

    def __init__(self, port, key=None, drop=None, landed_state=1, prearm_ok=True,
                 stop_after_s=None, hover=0.62, deadband=0.40):  # fmt: skip
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=1, source_component=1
        )
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None)
        self.drop = dict(drop or {})  # command id -> how many attempts to ignore
        self.landed_state_override = landed_state
        self.prearm_ok = prearm_ok
        self.stop_after_s = stop_after_s
        self.hover, self.deadband = hover, deadband
        self.tick = 0
        self.dt = 1.0 / 36.0
        self.received: list[tuple[float, object]] = []
        self.armed = False
        self.mode = HOLD
        self.z = 0.0
        self.vz = 0.0
        self.thrust = 0.0
        self.last_sp_t = -10.0
        self.pending_acks: list[tuple[int, int]] = []
        self.stop_flag = threading.Event()
        self.engaged = False
        self.max_alt = 0.0
        self.error: BaseException | None = None

    @property
    def t(self) -> float:
        return self.tick * self.dt

    def _handle(self, m) -> bool:
        mt = m.get_type()
        if mt == "BAD_DATA":
            return False
        self.received.append((self.t, m))
        if mt == "SET_ATTITUDE_TARGET":
            self.last_sp_t = self.t
            self.thrust = m.thrust
            return True
        if mt == "COMMAND_LONG":
            cid = int(m.command)
            if self.drop.get(cid, 0) > 0:
                self.drop[cid] -= 1
                return False
            self.pending_acks.append((cid, self._command(cid, m)))
        return False

    def _command(self, cid, m) -> int:
        if cid == ml.MAV_CMD_SET_MESSAGE_INTERVAL:
            return ml.MAV_RESULT_ACCEPTED
        if cid == ml.MAV_CMD_COMPONENT_ARM_DISARM:
            if m.param1 == 1:
                if self.z > 0.05 or not self.prearm_ok:
                    return ml.MAV_RESULT_TEMPORARILY_REJECTED
                self.armed = True
            else:
                if self.z > 0.05:
                    return ml.MAV_RESULT_TEMPORARILY_REJECTED
                self.armed = False
            return ml.MAV_RESULT_ACCEPTED
        if cid == ml.MAV_CMD_DO_SET_MODE:
            if int(m.param2) == 6:
                if self.t - self.last_sp_t > 1.0:
                    return ml.MAV_RESULT_TEMPORARILY_REJECTED
                self.mode = OFFBOARD
            elif int(m.param2) == 4 and int(m.param3) == 6:
                self.mode = LAND
            return ml.MAV_RESULT_ACCEPTED
        if cid == ml.MAV_CMD_NAV_LAND:
            self.mode = LAND
            return ml.MAV_RESULT_ACCEPTED
        return ml.MAV_RESULT_UNSUPPORTED

    def _physics(self):
        if self.armed and self.mode == OFFBOARD:
            th = self.thrust
            a = G * max(0.0, th - self.deadband) / (self.hover - self.deadband) - G
        elif self.armed and self.mode == LAND:
            a = 2.0 * (-0.7 - self.vz) if self.z > 0 else 0.0
        else:
            a = -G
        self.vz += a * self.dt
        self.z += self.vz * self.dt
        if self.z <= 0.0:
            self.z, self.vz = 0.0, max(0.0, self.vz)
        self.max_alt = max(self.max_alt, self.z)

    def _burst(self):
        mav = self.conn.mav
        tb = round(self.t * 1000)
        for cid, res in self.pending_acks:
            mav.command_ack_send(cid, res)
        self.pending_acks.clear()
        if self.tick % 36 == 0:
            base = ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                ml.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
            )
            mav.heartbeat_send(ml.MAV_TYPE_QUADROTOR, ml.MAV_AUTOPILOT_PX4, base, self.mode, 4)
        if self.tick % 7 == 0:
            bits = ml.MAV_SYS_STATUS_PREARM_CHECK | 3
            health = bits if self.prearm_ok else 3
            mav.sys_status_send(bits, bits, health, 0, 12000, -1, -1, 0, 0, 0, 0, 0, 0)
            ls = self.landed_state_override
            if ls == 1:
                ls = 1 if self.z <= 0.0 else 2
            mav.extended_sys_state_send(0, ls)
        mav.attitude_quaternion_send(tb, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        mav.highres_imu_send(int(self.t * 1e6), 0.0, 0.0, -G, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        mav.local_position_ned_send(tb, 0.0, 0.0, -self.z, 0.0, 0.0, -self.vz)

    def _drain(self, wait_s: float) -> bool:
        deadline = time.monotonic() + wait_s
        got = False
        while True:
            m = self.conn.recv_msg()
            if m is not None:
                got = self._handle(m) or got
                if got:
                    # pick up anything else already queued, then stop waiting
                    while (m := self.conn.recv_msg()) is not None:
                        self._handle(m)
                    return True
                continue
            if time.monotonic() >= deadline:
                return got
            time.sleep(0.0002)

    def run(self):
        try:
            while not self.stop_flag.is_set():
                if self.stop_after_s is not None and self.t >= self.stop_after_s:
                    return  # the vehicle "dies"
                self._physics()
                self._burst()
                if self.engaged:
                    self._drain(0.5)
                else:
                    self.engaged = self._drain(self.dt)
                self.tick += 1
        except BaseException as exc:  # surfaced by the test
            self.error = exc

    def stop(self):
        self.stop_flag.set()
        self.join(timeout=5)

    def of_type(self, mtype):
        return [(t, m) for t, m in self.received if m.get_type() == mtype]


def fly(peer_kwargs=None, duration=2.0, limits=None, key=None, log=None, **cfg_kw):
    port = free_udp_port()
    cfg = SessionConfig(
        url=f"udpin://127.0.0.1:{port}", duration_s=duration, heartbeat_timeout_wall_s=5.0,
        limits=limits or SafetyLimits(), signing_key=key, log_path=log, **cfg_kw,
    )  # fmt: skip
    out = io.StringIO()
    session = Session(cfg, PidPolicy(PidConfig(alt_sp_m=1.0)), out=out)
    peer = ScriptedAutopilot(port, **(peer_kwargs or {}))
    peer.start()
    try:
        code = session.run()
    finally:
        peer.stop()
    assert peer.error is None, peer.error
    return code, out.getvalue(), peer, session


# ---------------------------------------------------------------- URLs and keys
@pytest.mark.parametrize(
    ("url", "device"),
    [
        ("udpin://0.0.0.0:14540", "udpin:0.0.0.0:14540"),
        ("udpin://:14540", "udpin:0.0.0.0:14540"),
        ("udp://:14540", "udpin:0.0.0.0:14540"),
        ("udpout://127.0.0.1:14580", "udpout:127.0.0.1:14580"),
        ("tcpout://localhost:5760", "tcp:localhost:5760"),
        ("serial:///dev/ttyACM0:921600", "/dev/ttyACM0"),
    ],
)
def test_url_forms(url, device):
    u = parse_url(url)
    assert u.mavutil_device == device
    if u.scheme == "serial":
        assert u.baud == 921600


@pytest.mark.parametrize(
    "url", ["14540", "udpin://0.0.0.0", "udpout://:14540", "http://x:1", "udpin://h:99999",
            "serial://", "tcpout://host:port"],
)  # fmt: skip
def test_bad_url_names_expected_forms(url):
    with pytest.raises(UrlError) as ei:
        parse_url(url)
    text = str(ei.value)
    assert repr(url) in text
    assert "udpin://HOST:PORT" in text and "serial://DEVICE[:BAUD]" in text


def test_signing_key_formats(tmp_path):
    raw = bytes(range(32))
    assert parse_signing_key(raw) == raw
    assert parse_signing_key(raw.hex().encode() + b"\n") == raw
    with pytest.raises(SigningKeyError, match="31 bytes; expected 32 raw bytes or 64 hex"):
        parse_signing_key(b"x" * 31)
    with pytest.raises(SigningKeyError, match="not hexadecimal"):
        parse_signing_key(b"z" * 64)


def run_fly_cli(*args, timeout=30):
    return subprocess.run(
        [sys.executable, "-m", "controllers.cli", *args], cwd=REPO, capture_output=True,
        text=True, timeout=timeout,
    )  # fmt: skip


def test_cli_usage_errors_exit_2(tmp_path):
    r = run_fly_cli("pid", "--connect", "udp:/bad")
    assert r.returncode == 2 and "expected udpin://HOST:PORT" in r.stderr
    key = tmp_path / "k"
    key.write_bytes(b"short")
    r = run_fly_cli("pid", "--signing-key", str(key))
    assert r.returncode == 2 and "expected 32 raw bytes or 64 hex characters" in r.stderr
    r = run_fly_cli("pid", "--max-thrust", "1.5")
    assert r.returncode == 2 and "--max-thrust" in r.stderr
    r = run_fly_cli("nosuchpolicy")
    assert r.returncode == 2


def test_help_documents_units():
    r = run_fly_cli("pid", "--help")
    assert r.returncode == 0
    for opt in ("--connect", "--setpoint-alt", "--duration", "--log", "--signing-key",
                "--max-thrust", "--max-tilt-deg", "--ceiling-m", "--thrust-offset"):  # fmt: skip
        assert opt in r.stdout
    assert "[m]" in r.stdout and "[deg]" in r.stdout and "[0..1]" in r.stdout


def test_heartbeat_wait_timeout_message():
    port = free_udp_port()
    t0 = time.monotonic()
    r = run_fly_cli("pid", "--connect", f"udpin://127.0.0.1:{port}", "--heartbeat-timeout", "0.7")
    assert r.returncode == 1
    assert f"no autopilot HEARTBEAT on udpin://127.0.0.1:{port} within 0.7 s" in r.stderr
    assert time.monotonic() - t0 < 10


# ---------------------------------------------------------------- command state machine
def test_command_manager_retries_in_vehicle_time():
    cm = CommandManager(1, 1, retry_interval_s=0.5, max_attempts=3)
    pc = cm.submit(CommandSpec(400, (1, 0, 0, 0, 0, 0, 0), "ARM"))
    assert [c for _, c in cm.due(10.0)] == [0]
    assert cm.due(10.4) == []
    assert [c for _, c in cm.due(10.5)] == [1]
    assert [c for _, c in cm.due(11.0)] == [2]
    assert cm.due(11.5) == [] and pc.state is CommandState.TIMEOUT
    pc2 = cm.submit(CommandSpec(176, (1, 6, 0, 0, 0, 0, 0), "MODE"))
    cm.due(20.0)

    class Ack:
        command, result = 176, ml.MAV_RESULT_IN_PROGRESS

    cm.on_ack(Ack, 20.1)
    assert pc2.state is CommandState.IN_PROGRESS and cm.due(25.0) == []
    Ack.result = ml.MAV_RESULT_ACCEPTED
    cm.on_ack(Ack, 26.0)
    assert pc2.state is CommandState.ACCEPTED and not cm.busy()


# ---------------------------------------------------------------- whole sessions
def test_full_flight_lockstep_protocol(tmp_path):
    log = tmp_path / "c.csv"
    code, out, peer, session = fly(duration=3.0, log=str(log))
    assert code == 0, out
    expected = (
        "connecting to udpin://127.0.0.1",
        "vehicle found: PX4 (autopilot 12) system 1",
        "ARM: accepted",
        "DO_SET_MODE OFFBOARD: accepted",
        "-> LAND",
        "disarmed",
    )
    for line in expected:
        assert line in out, out
    assert peer.max_alt > 0.8  # it did climb toward 1 m
    assert not peer.armed and peer.z == 0.0
    # exactly one setpoint per sample, echoing its time_boot_ms, in order
    sp_times = [m.time_boot_ms for _, m in peer.of_type("SET_ATTITUDE_TARGET")]
    assert sp_times == sorted(set(sp_times))
    assert all(m.type_mask == 0x07 for _, m in peer.of_type("SET_ATTITUDE_TARGET"))
    assert all(m.get_msgbuf()[0] == 0xFD for _, m in peer.received)  # MAVLink 2 only
    # the first setpoint answers the first sample the controller saw: every later tick answered
    assert len(sp_times) == session.steps
    assert sp_times[-1] - sp_times[0] == pytest.approx((len(sp_times) - 1) * 1000 / 36, abs=20)
    # commands precede the setpoint of their step (the peer sees them first, same tick)
    rx = [(t, m) for t, m in peer.received
          if m.get_type() in ("COMMAND_LONG", "SET_ATTITUDE_TARGET")]  # fmt: skip
    n_cmd = 0
    for i, (t, m) in enumerate(rx):
        if m.get_type() == "COMMAND_LONG":
            n_cmd += 1
            sp = next(m2 for _, m2 in rx[i:] if m2.get_type() == "SET_ATTITUDE_TARGET")
            assert sp.time_boot_ms == round(t * 1000)  # same step, command first
    assert n_cmd >= 9  # 6 stream requests, ARM, OFFBOARD, LAND, DISARM
    intervals = [m for _, m in peer.of_type("COMMAND_LONG")
                 if m.command == ml.MAV_CMD_SET_MESSAGE_INTERVAL]  # fmt: skip
    assert len({int(m.param1) for m in intervals}) == 6
    lpn = [m for m in intervals if int(m.param1) == ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED]
    assert lpn and lpn[0].param2 == math.floor(1e6 / 36)
    # log complete: header + one row per step, phases all present
    rows = log.read_text().splitlines()
    assert len(rows) == session.steps + 1
    header = rows[0].split(",")
    assert header[:3] == ["t_s", "time_boot_ms", "phase"] and "alt_p" in header
    phases = {r.split(",")[2] for r in rows[1:]}
    assert {"starting", "arming", "offboard", "flying", "landing"} <= phases


def test_arm_retried_with_confirmation_counted_in_vehicle_time():
    code, out, peer, _ = fly(peer_kwargs={"drop": {400: 2}}, duration=1.0)
    assert code == 0, out
    arms = [(t, m) for t, m in peer.of_type("COMMAND_LONG") if m.command == 400 and m.param1 == 1]
    assert [m.confirmation for _, m in arms] == [0, 1, 2]
    gaps = [b[0] - a[0] for a, b in itertools.pairwise(arms)]
    assert all(abs(g - 0.5) < 0.03 for g in gaps), gaps


def test_signing_on_the_wire():
    key = bytes(range(1, 33))
    code, out, peer, _ = fly(peer_kwargs={"key": key}, duration=0.5, key=key)
    assert code == 0, out
    msgs = [m for _, m in peer.received]
    assert msgs and all(m._signed for m in msgs)
    assert peer.conn.mav.signing.goodsig_count >= len(msgs)
    assert peer.conn.mav.signing.badsig_count == 0


def test_wrong_signing_key_is_rejected_by_the_vehicle():
    port = free_udp_port()
    cfg = SessionConfig(url=f"udpin://127.0.0.1:{port}", heartbeat_timeout_wall_s=5.0,
                        first_sample_timeout_wall_s=2.0, preflight_timeout_s=2.0,
                        signing_key=b"\x01" * 32)  # fmt: skip
    peer = ScriptedAutopilot(port, key=b"\x02" * 32)
    peer.start()
    out = io.StringIO()
    try:
        code = run_session(cfg, PidPolicy(), out=out)
    finally:
        peer.stop()
    assert code == 1
    assert peer.conn.mav.signing.badsig_count > 0
    assert not peer.of_type("COMMAND_LONG") and not peer.armed
    # and fly takes nothing the vehicle signs with the other key (issue 17.3)
    assert "FAILED: no autopilot HEARTBEAT" in out.getvalue()


def test_arming_gate_not_on_ground():
    code, out, peer, _ = fly(peer_kwargs={"landed_state": 2}, preflight_timeout_s=1.0)
    assert code == 1
    assert "not on the ground (EXTENDED_SYS_STATE landed_state IN_AIR)" in out
    assert not [m for _, m in peer.of_type("COMMAND_LONG") if m.command == 400]


def test_arming_gate_prearm_unhealthy():
    code, out, peer, _ = fly(peer_kwargs={"prearm_ok": False}, preflight_timeout_s=1.0)
    assert code == 1 and "pre-arm checks fail" in out
    assert not [m for _, m in peer.of_type("COMMAND_LONG") if m.command == 400]


def test_ceiling_violation_lands():
    code, out, peer, _ = fly(duration=10.0, limits=SafetyLimits(ceiling_m=0.5))
    assert code == 1
    assert "SAFETY: height" in out and "above ceiling 0.5 m -> LAND" in out
    assert [m for _, m in peer.of_type("COMMAND_LONG") if m.command == ml.MAV_CMD_NAV_LAND]
    assert not peer.armed


def test_controller_exception_lands():
    class Broken(PidPolicy):
        def step(self, est, t_s):
            if t_s > 1.0:
                raise RuntimeError("boom")
            return super().step(est, t_s)

    port = free_udp_port()
    cfg = SessionConfig(url=f"udpin://127.0.0.1:{port}", duration_s=5.0)
    peer = ScriptedAutopilot(port)
    peer.start()
    out = io.StringIO()
    try:
        code = Session(cfg, Broken(PidConfig(alt_sp_m=1.0)), out=out).run()
    finally:
        peer.stop()
    assert code == 1
    assert "controller error: RuntimeError: boom -> LAND" in out.getvalue()
    assert "disarmed" in out.getvalue() and not peer.armed


def test_link_loss_lands_and_exits_1():
    port = free_udp_port()
    cfg = SessionConfig(url=f"udpin://127.0.0.1:{port}", link_timeout_s=1.0)
    peer = ScriptedAutopilot(port, stop_after_s=3.0)
    peer.start()
    out = io.StringIO()
    t0 = time.monotonic()
    code = run_session(cfg, PidPolicy(), out=out)
    peer.stop()
    assert code == 1
    assert "LINK LOST: no HEARTBEAT from the autopilot" in out.getvalue()
    assert time.monotonic() - t0 < 15


def test_flavor_px4_modes():
    f = Px4Flavor()
    assert f.mode_name(OFFBOARD) == "OFFBOARD" and f.is_attitude_mode(393216)
    assert f.mode_name(0x03040000) == "AUTO.LOITER" and f.is_landing_mode(LAND)
    cmd = f.attitude_mode_command()
    assert cmd.command_id == 176 and cmd.params[:2] == (1, 6)
