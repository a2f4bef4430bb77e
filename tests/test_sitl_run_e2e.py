"""End to end: the real vehicle (``sitl vehicle``) and the real controller (``fly pid``)."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import numpy as np
import pytest
from sitl_cli import run_args, sitl_run

from harness.runner.cli import run_command
from harness.scenario.metrics import mode_names, read_csv_columns

ROOT = Path(__file__).resolve().parents[1]
PID_HOVER = ROOT / "scenarios" / "pid_hover.toml"
ARTEFACTS = ("summary.json", "truth.csv", "controller.csv", "vehicle.tlog")
PLOTS = ("altitude", "thrust", "attitude", "lateral")


def pid_hover_variant(tmp_path: Path, name: str, *replacements: tuple[str, str]) -> Path:
    """scenarios/pid_hover.toml renamed to ``name``, with ``(old, new)`` text replacements."""
    text = PID_HOVER.read_text().replace('name = "pid_hover"', f'name = "{name}"')
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def run_scenario(scenario: Path, out: Path, plots: bool = False, **hooks) -> int:
    """``sitl run SCENARIO --out OUT --no-progress`` in this process (``hooks``: e.g.
    ``on_progress``); returns its exit code."""
    return run_command(run_args(scenario, out, no_plots=not plots), **hooks)


def plt_imread(path: Path) -> np.ndarray:
    from matplotlib.image import imread

    return imread(path)


def test_sitl_run_pid_hover_passes(tmp_path):
    out = tmp_path / "run"
    proc = sitl_run(PID_HOVER, out, timeout=240, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr + (out / "vehicle.log").read_text()[-2000:]
    for name in ARTEFACTS:
        assert (out / name).stat().st_size > 0, name
    for name in PLOTS:
        assert (out / "plots" / f"{name}.png").stat().st_size > 1000, name
    s = json.loads((out / "summary.json").read_text())
    assert s["passed"] is True and all(c["verdict"] == "pass" for c in s["criteria"])
    assert s["sim_time_s"] == pytest.approx(90.0, abs=0.05)
    # the one picture to open first: listed, the figure's size, not blank, the phases shaded
    assert s["files"]["overview"] == "overview.png"
    image = plt_imread(out / "overview.png")
    assert image.shape[1] == 1000 and image.shape[0] > 300
    rgb = image[..., :3].reshape(-1, 3)
    assert (rgb < 0.5).any(axis=1).mean() > 0.01, "overview.png is (nearly) blank"
    flying = np.array([0xF1, 0xD6, 0xEF]) / 255  # the shade of the session's 'flying' phase
    assert (np.abs(rgb - flying).max(axis=1) < 0.03).mean() > 0.2
    assert s["exit_codes"]["vehicle"] == 0
    # fly left by itself on the vehicle's POWEROFF heartbeat: no SIGINT from the runner
    assert s["processes"]["controller"]["stopped_by"] is None
    assert s["exit_codes"]["controller"] == 0
    truth = read_csv_columns(out / "truth.csv")
    assert truth["time_s"].size == pytest.approx(90 * 36, abs=2)
    # the tlog is readable by pymavlink (what mavlogdump.py uses)
    from pymavlink import mavutil

    mlog = mavutil.mavlink_connection(str(out / "vehicle.tlog"))
    types: set[str] = set()
    while (msg := mlog.recv_match()) is not None:
        types.add(msg.get_type())
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "SET_ATTITUDE_TARGET"} <= types


def test_controller_killed_mid_flight_fails_safe_and_reports_failure(tmp_path):
    out = tmp_path / "run"
    killed: list[float] = []

    def kill_at_30s(t_s, handles):
        if t_s >= 30.0 and not killed:
            handles.controller.send_signal(signal.SIGKILL)
            killed.append(t_s)

    assert run_scenario(PID_HOVER, out, plots=True, on_progress=kill_at_30s) == 1
    assert killed
    s = json.loads((out / "summary.json").read_text())
    assert s["passed"] is False
    assert s["processes"]["controller"]["exit_code"] == -signal.SIGKILL
    assert any("controller was killed by SIGKILL" in f for f in s["failures"])
    # complete logs: the vehicle ran to the end and recorded everything
    for name in ARTEFACTS:
        assert (out / name).stat().st_size > 0, name
    truth = read_csv_columns(out / "truth.csv")
    t = truth["time_s"]
    assert t[-1] == pytest.approx(90.0, abs=0.05)
    modes = mode_names(truth["mode"])
    assert set(modes[t < killed[0] - 1]) >= {"OFFBOARD"}
    after = set(modes[t > killed[0] + 5])
    assert after & {"LAND", "HOLD", "AUTO.LAND", "AUTO.LOITER"}, after
    assert s["metrics"]["failsafe_triggered"]["value"] is True
    assert s["metrics"]["crashed"]["value"] is False
    ctl = read_csv_columns(out / "controller.csv")
    assert ctl["t_s"][-1] > killed[0] - 2.0  # flushed at least every wall second
    # PX4 default COM_OBL_RC_ACT=0: offboard loss without RC -> HOLD: it stays up, no crash
    assert truth["crashed"].max() == 0


def test_fly_pid_against_realtime_vehicle(tmp_path):
    """Nothing depends on lockstep: the same `fly pid` against a real-time paced vehicle."""
    scen = pid_hover_variant(
        tmp_path, "pid_hover_realtime",
        ("duration_s = 90.0", "duration_s = 14.0"),
        ('clock = "lockstep"', 'clock = "realtime"\nspeed = 1.0'),
        ("over [30, 90]", "over [9, 14]"),
        ("rmse_alt_m < 0.05", "rmse_alt_m < 0.10"),
        ("over [10, 90]", "over [5, 14]"),
    )  # fmt: skip
    out = tmp_path / "run"
    code = run_scenario(scen, out)
    s = json.loads((out / "summary.json").read_text())
    assert code == 0, s["failures"]
    assert s["wall_time_s"] >= 13.0  # really paced at wall clock
    truth = read_csv_columns(out / "truth.csv")
    late = truth["time_s"] > 9
    assert np.all(np.abs(truth["agl_m"][late] - 2.0) < 0.15)


def test_fly_through_its_ceiling_is_a_flyaway_with_its_verdict_in_the_summary(tmp_path):
    """fly's safety layer lands a vehicle that climbs through its ceiling and exits 1: the
    summary carries fly's own verdict, and a sweep counts the run as a fly-away, not as "never
    airborne" (it ends the test window on the ground)."""
    from harness.study.aggregate import result_from_summary

    scen = pid_hover_variant(
        tmp_path, "pid_ceiling",
        ("duration_s = 90.0", "duration_s = 40.0"),
        ('"fly pid --setpoint-alt 2.0"', '"fly pid --setpoint-alt 2.0 --ceiling-m 1.2"'),
        ("over [30, 90]", "over [20, 40]"),
        ("over [10, 90]", "over [20, 40]"),
    )  # fmt: skip
    out = tmp_path / "run"
    assert run_scenario(scen, out) == 1
    s = json.loads((out / "summary.json").read_text())
    ctl = s["processes"]["controller"]
    assert ctl["exit_code"] == 1 and ctl["failed"]
    assert "above ceiling 1.2 m" in ctl["last_line"], ctl
    assert any("mid-run" in f and "above ceiling" in f for f in s["failures"]), s["failures"]
    truth = read_csv_columns(out / "truth.csv")
    assert truth["on_ground"][truth["time_s"] > 20].mean() > 0.5  # landed by fly
    r = result_from_summary(s, 0, truth=truth, setpoint_m=2.0)
    assert r.failure_mode == "flyaway", (r.failure_mode, r.detail)
