"""``fly pid`` (subprocess) against ``sitl vehicle --flavor px4`` and ``--flavor ardupilot``.

PX4: the controller binds udpin first, the vehicle sends to it (PX4 SITL's offboard link).
ArduPilot: the vehicle is a TCP server like ArduCopter SITL's 5760 (a free port here, with
``--no-default-link``) and ``fly --connect tcpout://...`` is its client. Hover quality comes from
the vehicle's ground truth CSV.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
from flyproc import PY, FlightProcesses, hover_metrics


def free_port(kind=socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_listening(port: int, proc: subprocess.Popen, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, "vehicle exited"
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.1)
    raise AssertionError(f"nothing listens on tcp {port}")


class Flight(FlightProcesses):
    def __init__(self, tmp: Path, flavor: str, clock: str, fly_args=(), vehicle_args=()):
        self._open(tmp)
        vehicle_cmd = [PY, "-m", "harness.cli", "vehicle", "--flavor", flavor, "--clock", clock,
                       "--noise-free", "--truth-csv", str(self.truth), *vehicle_args]  # fmt: skip
        fly_cmd = [PY, "-m", "controllers.cli", "pid", "--setpoint-alt", "2.0",
                   "--log", str(self.log), *fly_args]  # fmt: skip
        if flavor == "px4":
            port = free_port(socket.SOCK_DGRAM)
            self.fly = self._start(
                [*fly_cmd, "--connect", f"udpin://127.0.0.1:{port}"], self.fly_out
            )
            time.sleep(0.5)
            self.vehicle = self._start(
                [*vehicle_cmd, "--mavlink", f"udpout://127.0.0.1:{port}"], self.veh_out
            )
        else:
            port = free_port()
            self.vehicle = self._start(
                [*vehicle_cmd, "--no-default-link", "--mavlink", f"tcpin://127.0.0.1:{port}"],
                self.veh_out,
            )
            wait_listening(port, self.vehicle)
            self.fly = self._start(
                [*fly_cmd, "--connect", f"tcpout://127.0.0.1:{port}"], self.fly_out
            )


@pytest.fixture
def flight(tmp_path):
    made = []

    def make(*a, **kw):
        f = Flight(tmp_path / f"f{len(made)}", *a, **kw)
        made.append(f)
        return f

    for i in range(4):
        (tmp_path / f"f{i}").mkdir()
    yield make
    for f in made:
        f.close()


EXPECTED = {
    "px4": ("vehicle found: PX4 (autopilot 12)", "DO_SET_MODE OFFBOARD: accepted"),
    "ardupilot": (
        "vehicle found: ArduPilot (autopilot 3)",
        "GUID_OPTIONS = 8: SET_ATTITUDE_TARGET thrust is raw thrust",
        "DO_SET_MODE GUIDED_NOGPS: accepted",
        "vehicle ARMED, mode GUIDED_NOGPS",
        "DO_SET_MODE LAND: accepted",
    ),
}


@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_fly_pid_holds_2m(flight, flavor, clock):
    duration = 35.0 if clock == "lockstep" else 25.0
    vehicle_args = ["--param", "GUID_OPTIONS=8"] if flavor == "ardupilot" else []
    vehicle_args += ["--speed", "4"] if clock == "realtime" else ["--lockstep-start", "free-run"]
    f = flight(flavor, clock, fly_args=["--duration", f"{duration:g}"], vehicle_args=vehicle_args)
    code = f.wait_fly(timeout=150)
    out = f.output
    assert code == 0, out
    for line in (*EXPECTED[flavor], "ARM: accepted", "policy in control", "landed and disarmed"):
        assert line in out, out
    rmse, lat = hover_metrics(f, 10.0, duration)
    print(f"{flavor} {clock}: altitude RMSE {rmse * 100:.2f} cm, lateral max {lat * 100:.2f} cm")
    assert rmse < 0.05 and lat < 0.10


def test_guid_options_0_refused(flight):
    f = flight("ardupilot", "lockstep", fly_args=["--duration", "5"])
    code = f.wait_fly(timeout=60)
    out = f.output
    assert code == 1, out
    assert "GUID_OPTIONS = 0: bit 3 (8) is clear" in out and "Refusing to fly" in out, out
    assert "--allow-param-write" in out
    assert "ARM" not in out.replace("ARMING_CHECK", ""), out  # never armed
    assert "ARMING_CHECK" not in out  # and never touched


def test_guid_options_0_set_with_allow_param_write(flight):
    f = flight("ardupilot", "lockstep", fly_args=["--duration", "6", "--allow-param-write"],
               vehicle_args=["--param", "GUID_OPTIONS=1"])  # fmt: skip
    code = f.wait_fly(timeout=90)
    out = f.output
    assert code == 0, out
    assert "PARAM_SET GUID_OPTIONS 9 (was 1" in out, out  # other bits kept
    assert "GUID_OPTIONS set to 9 (was 1; PARAM_SET echoed)" in out, out
    assert out.index("GUID_OPTIONS set to 9") < out.index("ARM: accepted")
    assert "landed and disarmed" in out


def test_prearm_failure_reported(flight):
    """Pre-arm checks that never pass: fly waits, reports ArduPilot's PreArm reason, never arms."""
    f = flight(
        "ardupilot",
        "lockstep",
        fly_args=["--duration", "5", "--preflight-timeout", "35"],
        vehicle_args=["--param", "GUID_OPTIONS=8", "--param", "SIM_PREARM_S=50"],
    )
    code = f.wait_fly(timeout=120)
    out = f.output
    assert code == 1, out
    assert "vehicle says: PreArm: EKF attitude is bad" in out, out
    assert "not ready to arm after 35 s: pre-arm checks fail" in out, out
    assert "PreArm: EKF attitude is bad" in out.splitlines()[-1], out
    assert "ARM: accepted" not in out


def test_ardupilot_lockstep_wait_first_is_deterministic(tmp_path):
    """Streams only on request + --lockstep-start wait: the vehicle holds tick 0, publishes it
    afresh once fly asks for LOCAL_POSITION_NED, and two runs give identical controller logs."""
    logs = []
    for i in range(2):
        d = tmp_path / f"run{i}"
        d.mkdir()
        args = ["--param", "GUID_OPTIONS=8", "--lockstep-start", "wait"]
        f = Flight(d, "ardupilot", "lockstep", fly_args=["--duration", "6"], vehicle_args=args)
        try:
            assert f.wait_fly(timeout=90) == 0, f.output
            logs.append(f.log.read_bytes())
        finally:
            f.close()
    assert logs[0] == logs[1]


def test_guid_options_cleared_in_flight_lands(flight):
    """Another GCS clears GUID_OPTIONS bit 3 mid-flight: fly sees the PARAM_VALUE broadcast and
    lands instead of feeding raw thrust into the climb-rate interface."""
    import os

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    f = flight("ardupilot", "realtime", fly_args=["--duration", "60"],
               vehicle_args=["--param", "GUID_OPTIONS=8", "--speed", "2"])  # fmt: skip
    deadline = time.monotonic() + 60
    while "policy in control" not in f.output:
        assert time.monotonic() < deadline and f.fly.poll() is None, f.output
        time.sleep(0.2)
    time.sleep(2.0)
    port = int(f.vehicle.args[f.vehicle.args.index("--mavlink") + 1].rsplit(":", 1)[1])
    gcs = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=254)
    try:
        gcs.mav.param_set_send(1, 1, b"GUID_OPTIONS", 0.0, mavutil.mavlink.MAV_PARAM_TYPE_INT32)
        code = f.wait_fly(timeout=90)
    finally:
        gcs.close()
    out = f.output
    assert code == 1, out
    assert "no longer reads thrust as raw thrust (GUID_OPTIONS) -> LAND" in out, out
    assert "landed and disarmed" in out, out


def test_sigint_mid_flight_lands_with_mode_land(flight):
    f = flight("ardupilot", "lockstep", vehicle_args=["--param", "GUID_OPTIONS=8"])
    deadline = time.monotonic() + 60
    while "policy in control" not in f.output:
        assert time.monotonic() < deadline and f.fly.poll() is None, f.output
        time.sleep(0.2)
    time.sleep(1.0)
    f.fly.send_signal(signal.SIGINT)
    code = f.wait_fly(timeout=60)
    out = f.output
    assert code == 1, out
    assert "interrupted (SIGINT) -> LAND" in out and "DO_SET_MODE LAND: accepted" in out, out
    assert "vehicle ARMED, mode LAND" in out and "landed and disarmed" in out, out
    assert float(f.rows()[-1]["agl_m"]) < 0.2
