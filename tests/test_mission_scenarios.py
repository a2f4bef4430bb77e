"""Scenarios that script the autopilot's own flight (issue 19, item 5): the position metrics
(position_error_m, arrived, mode_seen) on synthetic data with known answers, and a real
``sitl run`` of a scripted OFFBOARD flight (streamed SET_POSITION_TARGET_LOCAL_NED events, the
`sitl gcs` controller) that gives the same truth.csv and controller.csv bytes twice, marks each
command's result on the truth log and says what a bad mode name is."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from sitl_cli import sitl_run

from harness.scenario import RunData, SetpointSchedule, evaluate_metric, parse_criterion

ROOT = Path(__file__).resolve().parents[1]
HZ = 36.0


def _run_data(duration_s=20.0) -> RunData:
    t = np.arange(0, duration_s + 1e-9, 1 / HZ)
    north = np.clip(t - 5.0, 0.0, 10.0)  # flies 10 m north from t = 5 to 15
    alt = np.full_like(t, 3.0)
    mode = np.where(t < 15.0, "HOLD", "RTL")
    cols = {
        "time_s": t, "north_m": north, "east_m": np.zeros_like(t), "alt_m": alt,
        "agl_m": alt.copy(), "on_ground": np.zeros_like(t), "armed": np.ones_like(t),
        "mode": mode.astype(str),
    }  # fmt: skip
    return RunData(cols, SetpointSchedule.constant(3.0), duration_s, alt_reference="origin")


def test_position_metrics_known_answers():
    data = _run_data()
    err = evaluate_metric("position_error_m", data, (0.0, 5.0), {"alt_m": 3.0})
    assert err.value == 0.0
    err = evaluate_metric("position_error_m", data, (5.0, 20.0), {"north_m": 10.0, "alt_m": 3.0,
                                                                  "stat": "final"})  # fmt: skip
    assert err.value == 0.0
    horizontal = evaluate_metric("position_error_m", data, (0.0, 20.0), {"north_m": 10.0})
    assert math.isclose(horizontal.value, 10.0)  # alt_m nan: horizontal distance only
    assert evaluate_metric("arrived", data, (0.0, 20.0), {"north_m": 10.0, "alt_m": 3.0}).value
    assert not evaluate_metric("arrived", data, (0.0, 14.0), {"north_m": 10.0}).value
    assert evaluate_metric("mode_seen", data, (10.0, 20.0), {"name": "RTL"}).value
    assert not evaluate_metric("mode_seen", data, (0.0, 14.0), {"name": "RTL"}).value
    text = "position_error_m(north_m=-3.5, east_m=2, stat=rmse) < 0.2 over [1, 2]"
    c = parse_criterion(text, duration_s=20.0)
    assert c.params == {"north_m": -3.5, "east_m": 2.0, "stat": "rmse"}


def test_scripted_offboard_flight_is_deterministic_and_marks_results(tmp_path):
    scenario = ROOT / "scenarios" / "regression" / "reg_px4_offboard_position.toml"
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        proc = sitl_run(scenario, out, "--no-plots", timeout=300, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr[-2000:]
        runs.append(out)
    for log in ("truth.csv", "controller.csv"):
        assert (runs[0] / log).read_bytes() == (runs[1] / log).read_bytes(), log
    truth = (runs[0] / "truth.csv").read_text()
    for mark in ("arm:ACCEPTED", "mode:ACCEPTED", "land:ACCEPTED", "mode:OFFBOARD", "mode:LAND"):
        assert mark in truth, mark
    header, *rows = (runs[0] / "controller.csv").read_text().splitlines()
    assert header.startswith("time_s,north_m,east_m,down_m") and len(rows) > 45 * 36
    assert "OFFBOARD" in {r.split(",")[7] for r in rows}
    summary = json.loads((runs[0] / "summary.json").read_text())
    assert summary["passed"] and summary["processes"]["controller"]["exit_code"] == 0


BAD_MODE = """
[scenario]
name = "bad_mode"
duration_s = 4.0
[vehicle]
clock = "lockstep"
noise_free = true
[controller]
command = "sitl gcs"
[[setpoints]]
t_s = 0.0
alt_m = 3.0
[[events]]
t_s = 1.0
type = "mode"
params = { name = "WARP_DRIVE" }
[[criteria]]
expr = "not crashed"
"""


def test_bad_mode_name_is_marked_not_raised(tmp_path):
    path = tmp_path / "bad_mode.toml"
    path.write_text(BAD_MODE)
    proc = sitl_run(path, tmp_path / "out", "--no-plots", timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "mode:WARP_DRIVE unknown to PX4" in (tmp_path / "out" / "truth.csv").read_text()
