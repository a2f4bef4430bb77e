"""Failure injection from scenario files, as a user runs them (issue 20, item 4): ``sitl run``
on scenarios/px4_gps_loss_descend.toml (GPS off in HOLD -> position-loss Descend) and
scenarios/hover_battery_land.toml (fly pid; the battery drops below BAT_CRIT_THR -> the battery
failsafe lands it), judged by their own criteria; what a ground station saw read back from the
run's vehicle.tlog; the same truth.csv/controller.csv bytes in-process and as two processes."""

from __future__ import annotations

import json
import os
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from sitl_cli import sitl_run

from harness.scenario.metrics import read_csv_columns

REPO = Path(__file__).resolve().parents[1]


def _run(tmp_path: Path, name: str, *flags: str) -> tuple[Path, dict]:
    out = tmp_path / (name + "".join(flags).replace("-", "_"))
    proc = sitl_run(REPO / "scenarios" / f"{name}.toml", out, "--no-plots", *flags,
                    timeout=300, cwd=tmp_path)  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert proc.returncode == 0 and summary["passed"], (proc.stderr, summary["failures"])
    return out, summary


def _marks(out: Path) -> list[tuple[float, str]]:
    truth = read_csv_columns(out / "truth.csv")
    return [(float(t), m) for t, e in zip(truth["time_s"], truth["event"], strict=True)
            if str(e) not in ("", "nan") for m in str(e).split("|")]  # fmt: skip


def _sent(tlog: Path, mtype: str, t0: float, t1: float) -> list:
    """Messages of ``mtype`` the vehicle sent between t0 and t1 [s of sim time]."""
    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    out = []
    while (m := log.recv_match(type=mtype)) is not None:
        if m.get_srcSystem() == 1 and t0 <= m._timestamp < t1:
            out.append(m)
    return out


def test_gps_loss_in_hold_descends_and_the_gcs_sees_it(tmp_path):
    out, _ = _run(tmp_path, "px4_gps_loss_descend")
    marks = dict((m, t) for t, m in reversed(_marks(out)))
    assert abs(marks["inject:gps:off"] - 15.0) < 0.03
    assert abs(marks["estimate:xy_invalid"] - 20.0) < 0.03
    assert abs(marks["failsafe:descend"] - 20.0) < 0.03 and "disarmed" in marks
    tlog = out / "vehicle.tlog"
    assert all(m.fix_type == 3 for m in _sent(tlog, "GPS_RAW_INT", 1.0, 15.0))
    lost = _sent(tlog, "GPS_RAW_INT", 16.1, 40.0)
    assert lost and all(m.fix_type == 0 and m.satellites_visible == 0 for m in lost)
    assert _sent(tlog, "GLOBAL_POSITION_INT", 15.0, 19.9)
    assert not _sent(tlog, "GLOBAL_POSITION_INT", 20.1, 40.0)
    assert not any(m.onboard_control_sensors_health & 32
                   for m in _sent(tlog, "SYS_STATUS", 17.1, 40.0))  # fmt: skip


def test_battery_failsafe_lands_fly_pid_the_same_in_process(tmp_path):
    out, summary = _run(tmp_path, "hover_battery_land")
    ctl = summary["processes"]["controller"]
    assert ctl["failed"] is False and ctl["stopped_by"] == "failsafe", ctl
    marks = [m for _, m in _marks(out)]
    assert {"battery:critical", "failsafe:land", "mode:LAND", "disarmed"} <= set(marks)
    states = {m.charge_state for m in _sent(out / "vehicle.tlog", "BATTERY_STATUS", 20.1, 30.0)}
    assert states == {3}  # MAV_BATTERY_CHARGE_STATE_CRITICAL
    inproc, _ = _run(tmp_path, "hover_battery_land", "--in-process")
    for name in ("truth.csv", "controller.csv"):
        assert (out / name).read_bytes() == (inproc / name).read_bytes(), name
