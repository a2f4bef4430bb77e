"""``sitl vehicle --instance N`` (issue 20, item 5): each firmware's multi-vehicle conventions,
a clear error for a second vehicle on the same instance, and two instances flown at once by two
``fly`` processes, each on its own ports and system id."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from harness.dynamics.frames import EARTH_RADIUS_M
from harness.scenario.metrics import read_csv_columns
from harness.vehicle_instances import Instance, InstanceError

REPO = Path(__file__).resolve().parents[1]


def test_each_firmwares_ports_system_ids_and_homes():
    px4 = [Instance(n) for n in (0, 1, 9, 10)]
    assert [i.offboard_port for i in px4] == [14540, 14541, 14549, 14549]  # px4-rc.mavlink
    assert px4[1].link_urls() == ("udpout://127.0.0.1:14541", "udpout://127.0.0.1:14550")
    assert px4[1].params() == {"MAV_SYS_ID": 2.0}
    lat, lon = px4[1].home(47.0, 8.0)
    assert (lat - 47.0) * math.pi / 180 * EARTH_RADIUS_M == pytest.approx(3.0) and lon == 8.0
    ap = Instance(2, "ardupilot")
    assert ap.link_urls() == ("tcpin://0.0.0.0:5780",) and ap.params() == {"SYSID_THISMAV": 3.0}
    assert ap.home(47.0, 8.0) == (47.0, 8.0)  # -I N keeps the home
    with pytest.raises(InstanceError, match=r"0\.\.254"):
        Instance(255)


def _vehicle(*args: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "harness.cli", "vehicle", *args]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip


@pytest.mark.parametrize(
    ("flavor", "port"), [("px4", "UDP port 14587"), ("ardupilot", "port 5830 is in use")]
)
def test_a_second_vehicle_on_the_same_instance_names_the_port(flavor, port):
    first = _vehicle("--flavor", flavor, "--instance", "7", "--duration", "60")
    try:
        deadline = time.monotonic() + 30
        while True:  # the first one holds its ports once it has announced its links
            line = first.stderr.readline()
            assert line and time.monotonic() < deadline, "the first vehicle did not start"
            if "MAVLink on" in line:
                break
        time.sleep(0.3)
        second = subprocess.run(
            [sys.executable, "-m", "harness.cli", "vehicle", "--flavor", flavor,
             "--instance", "7", "--duration", "1"],
            cwd=REPO, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
    finally:
        first.terminate()
        first.wait(10)
    assert second.returncode == 2, second.stderr
    assert port in second.stderr and "--instance" in second.stderr, second.stderr
    assert "Traceback" not in second.stderr


def test_two_instances_fly_at_once_with_two_fly_processes(tmp_path):
    flies, vehicles = [], []
    try:
        for n in (1, 2):
            flies.append(subprocess.Popen(
                [sys.executable, "-m", "controllers.cli", "pid", "--setpoint-alt", str(n + 1),
                 "--connect", f"udpin://127.0.0.1:{14540 + n}", "--duration", "25",
                 "--log", str(tmp_path / f"controller{n}.csv")],
                cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            ))  # fmt: skip
        time.sleep(1.5)  # each fly binds its port first, as sitl run starts them
        for n in (1, 2):
            vehicles.append(_vehicle(
                "--instance", str(n), "--clock", "lockstep", "--lockstep-start", "wait",
                "--speed", "0", "--duration", "20", "--noise-free",
                "--truth-csv", str(tmp_path / f"truth{n}.csv"),
                "--tlog", str(tmp_path / f"vehicle{n}.tlog"),
            ))  # fmt: skip
        for v in vehicles:
            assert v.wait(120) == 0, v.stderr.read()
        logs = [f.communicate(timeout=60)[0] for f in flies]
    finally:
        for p in flies + vehicles:
            if p.poll() is None:
                p.kill()
    for n, log in zip((1, 2), logs, strict=True):
        assert f"system {n + 1} component 1" in log, log  # fly found its own vehicle
        truth = read_csv_columns(tmp_path / f"truth{n}.csv")
        t, alt = truth["time_s"], truth["alt_m"]
        assert abs(alt[t > 15].mean() - (n + 1)) < 0.1, (n, alt[t > 15].mean())
    # each sent as its own system, from its own start point (instance 2: 3 m further north)
    lats = []
    for n in (1, 2):
        log = mavutil.mavlink_connection(str(tmp_path / f"vehicle{n}.tlog"), dialect="common")
        m = log.recv_match(type="GLOBAL_POSITION_INT")
        assert m.get_srcSystem() == n + 1
        lats.append(m.lat * 1e-7)
    assert (lats[1] - lats[0]) * math.pi / 180 * EARTH_RADIUS_M == pytest.approx(3.0, abs=0.1)
