"""``fly pid`` as a subprocess against the simulated vehicle (``python -m harness.cli vehicle``).

The controller binds udpin first (as `sitl run` does), then the vehicle starts with udpout to it.
Hover quality is read from the vehicle's ground truth CSV (truth agl, north, east) over a 60 s
window of the flight; the controller CSV must be complete (one row per step, header intact).
"""

from __future__ import annotations

import csv
import math
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Flight:
    def __init__(self, tmp: Path, fly_args=(), vehicle_args=(), clock="lockstep"):
        self.port = free_udp_port()
        self.log = tmp / "fly.csv"
        self.truth = tmp / "truth.csv"
        self.fly_out = open(tmp / "fly.out", "w+")  # noqa: SIM115
        self.veh_out = open(tmp / "vehicle.out", "w+")  # noqa: SIM115
        self.fly = subprocess.Popen(
            [PY, "-m", "controllers.cli", "pid", "--connect", f"udpin://127.0.0.1:{self.port}",
             "--setpoint-alt", "2.0", "--log", str(self.log), *fly_args],
            cwd=REPO, stdout=self.fly_out, stderr=subprocess.STDOUT,
        )  # fmt: skip
        time.sleep(0.5)  # let fly bind its port
        self.vehicle = subprocess.Popen(
            [PY, "-m", "harness.cli", "vehicle", "--clock", clock, "--noise-free",
             "--mavlink", f"udpout://127.0.0.1:{self.port}", "--truth-csv", str(self.truth),
             *vehicle_args],
            cwd=REPO, stdout=self.veh_out, stderr=subprocess.STDOUT,
        )  # fmt: skip

    def wait_fly(self, timeout: float) -> int:
        try:
            return self.fly.wait(timeout=timeout)
        finally:
            self.stop_vehicle()

    def stop_vehicle(self) -> None:
        if self.vehicle.poll() is None:
            self.vehicle.send_signal(signal.SIGINT)
            try:
                self.vehicle.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.vehicle.kill()
                self.vehicle.wait()

    def close(self) -> None:
        for p in (self.fly, self.vehicle):
            if p.poll() is None:
                p.kill()
                p.wait()
        self.fly_out.close()
        self.veh_out.close()

    @property
    def output(self) -> str:
        self.fly_out.flush()
        self.fly_out.seek(0)
        return self.fly_out.read()

    def rows(self) -> list[dict]:
        with open(self.log, newline="") as f:
            return list(csv.DictReader(f))

    def wait_flying(self, t_min: float, timeout: float) -> None:
        """Until the controller log shows >= t_min s of policy control."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.log.exists():
                fl = [
                    r for r in self.rows() if r["phase"] == "flying" and r.get("event") is not None
                ]
                if fl and float(fl[-1]["t_s"]) - float(fl[0]["t_s"]) >= t_min:
                    return
            assert self.fly.poll() is None, self.output
            time.sleep(0.1)
        raise AssertionError(f"not flying for {t_min} s within {timeout} s\n{self.output}")


@pytest.fixture
def flight_factory(tmp_path):
    made = []

    def make(*a, **kw):
        f = Flight(tmp_path, *a, **kw)
        made.append(f)
        return f

    yield make
    for f in made:
        f.close()


def hover_metrics(flight: Flight, t_from: float, t_to: float, north=0.0, east=0.0):
    """RMSE of truth agl vs 2 m and max horizontal distance, window relative to control start."""
    rows = flight.rows()
    t0 = float(next(r for r in rows if r["phase"] == "flying")["t_s"])
    with open(flight.truth, newline="") as f:
        truth = list(csv.DictReader(f))
    win = [r for r in truth if t0 + t_from <= float(r["time_s"]) < t0 + t_to]
    assert len(win) > 0.9 * 36 * (t_to - t_from)
    err = [float(r["agl_m"]) - 2.0 for r in win]
    rmse = math.sqrt(sum(e * e for e in err) / len(err))
    lat = max(math.hypot(float(r["north_m"]) - north, float(r["east_m"]) - east) for r in win)
    return rmse, lat


def assert_log_complete(flight: Flight) -> list[dict]:
    text = flight.log.read_text()
    assert text.endswith("\n")
    lines = text.splitlines()
    n = len(lines[0].split(","))
    assert all(len(line.split(",")) == n for line in lines)
    return flight.rows()


def test_fly_pid_lockstep_holds_2m(flight_factory):
    f = flight_factory(
        fly_args=["--duration", "75", "--setpoint-north", "1.0", "--setpoint-east", "-0.5"],
        vehicle_args=["--lockstep-start", "wait"],
    )
    code = f.wait_fly(timeout=120)
    out = f.output
    assert code == 0, out
    expected = (
        "vehicle found: PX4 (autopilot 12) system 1 component 1",
        "ARM: accepted",
        "policy in control",
        "duration 75 s reached -> LAND",
        "landed and disarmed",
    )
    for line in expected:
        assert line in out, out
    rmse, lat = hover_metrics(f, 10.0, 70.0, north=1.0, east=-0.5)
    print(f"lockstep: altitude RMSE {rmse * 100:.2f} cm, lateral max {lat * 100:.2f} cm")
    assert rmse < 0.05 and lat < 0.10
    rows = assert_log_complete(f)
    assert [r["phase"] for r in rows][-1] in ("landing", "disarming", "done")


def test_fly_pid_realtime_speed_holds_2m(flight_factory):
    f = flight_factory(fly_args=["--duration", "25"], vehicle_args=["--speed", "4"],
                       clock="realtime")  # fmt: skip
    code = f.wait_fly(timeout=90)
    assert code == 0, f.output
    rmse, lat = hover_metrics(f, 10.0, 25.0)
    print(f"realtime x4: altitude RMSE {rmse * 100:.2f} cm, lateral max {lat * 100:.2f} cm")
    assert rmse < 0.05 and lat < 0.10


def test_sigint_mid_flight_lands_then_disarms(flight_factory):
    f = flight_factory(vehicle_args=["--lockstep-start", "wait"])
    f.wait_flying(5.0, timeout=60)
    f.fly.send_signal(signal.SIGINT)
    code = f.wait_fly(timeout=60)
    out = f.output
    assert code == 1, out
    assert "interrupted (SIGINT) -> LAND" in out
    assert "NAV_LAND: accepted" in out and "landed and disarmed" in out
    rows = assert_log_complete(f)
    phases = [r["phase"] for r in rows]
    assert "landing" in phases and phases.index("landing") > phases.index("flying")
    assert float(rows[-1]["agl_m"]) < 0.2


def test_vehicle_killed_is_link_loss(flight_factory):
    f = flight_factory(
        fly_args=["--link-timeout", "1.5"], vehicle_args=["--lockstep-start", "wait"]
    )
    f.wait_flying(3.0, timeout=60)
    f.vehicle.kill()
    t_kill = time.monotonic()
    code = f.fly.wait(timeout=20)
    assert code == 1, f.output
    assert time.monotonic() - t_kill < 6
    assert "LINK LOST: no HEARTBEAT from the autopilot" in f.output
    assert_log_complete(f)


def test_lockstep_run_is_deterministic(tmp_path):
    """Two lockstep flights give byte-identical controller logs (everything on vehicle time)."""
    logs = []
    for i in range(2):
        d = tmp_path / f"run{i}"
        d.mkdir()
        f = Flight(d, fly_args=["--duration", "8"], vehicle_args=["--lockstep-start", "wait"])
        try:
            assert f.wait_fly(timeout=60) == 0, f.output
            logs.append(f.log.read_bytes())
        finally:
            f.close()
    assert logs[0] == logs[1]


def test_controllers_never_import_harness():
    code = (
        "import sys, controllers.cli, controllers.link.session, controllers.policies.pid;"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('harness', 'aircraft')];"
        "assert not bad, bad"
    )
    r = subprocess.run([PY, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
