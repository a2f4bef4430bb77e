"""``fly pid`` as a subprocess against the simulated vehicle (``python -m harness.cli vehicle``).

The controller binds udpin first (as `sitl run` does), then the vehicle starts with udpout to it.
Hover quality is read from the vehicle's ground truth CSV (truth agl, north, east) over a 60 s
window of the flight; the controller CSV must be complete (one row per step, header intact).
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest
from flyproc import PY, REPO, FlightProcesses, hover_metrics
from mavpeer import free_udp_port


class Flight(FlightProcesses):
    def __init__(self, tmp: Path, fly_args=(), vehicle_args=(), clock="lockstep"):
        self.port = free_udp_port()
        self._open(tmp)
        self.fly = self._start(
            [PY, "-m", "controllers.cli", "pid", "--connect", f"udpin://127.0.0.1:{self.port}",
             "--setpoint-alt", "2.0", "--log", str(self.log), *fly_args],
            self.fly_out,
        )  # fmt: skip
        time.sleep(0.5)  # let fly bind its port
        self.vehicle = self._start(
            [PY, "-m", "harness.cli", "vehicle", "--clock", clock, "--noise-free",
             "--mavlink", f"udpout://127.0.0.1:{self.port}", "--truth-csv", str(self.truth),
             *vehicle_args],
            self.veh_out,
        )  # fmt: skip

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


def test_vehicle_end_powers_off_and_fly_leaves_at_once(flight_factory):
    """At its end the vehicle says MAV_STATE_POWEROFF; fly ends its session on it, with exit 0,
    instead of landing blind and waiting for its link-loss timeout (exit 1, LINK LOST)."""
    f = flight_factory(
        fly_args=["--link-timeout", "30"],
        vehicle_args=["--lockstep-start", "wait", "--duration", "8"],
    )
    assert f.vehicle.wait(timeout=60) == 0, f.output
    t_end = time.monotonic()
    code = f.fly.wait(timeout=20)
    assert code == 0, f.output
    assert time.monotonic() - t_end < 5
    assert "vehicle is powering off (HEARTBEAT MAV_STATE_POWEROFF)" in f.output
    assert "done (ok): vehicle powered off" in f.output
    rows = assert_log_complete(f)
    assert float(rows[-1]["t_s"]) == pytest.approx(8.0, abs=0.05)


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
