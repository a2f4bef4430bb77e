"""``sitl run`` of a PID hover on vision only (the runner wires the camera stream)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("cv2")

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = """
[scenario]
name = "vision_hover_short"
duration_s = 25.0
[vehicle]
clock = "lockstep"
[controller]
command = "fly pid --setpoint-alt 1.5 --state-source vision"
[[setpoints]]
t_s = 0.0
alt_m = 1.5
[[criteria]]
expr = "rmse_alt_m < 0.05 over [15, 25]"
[[criteria]]
expr = "max_abs_lateral_m < 0.10 over [15, 25]"
[[criteria]]
expr = "not crashed"
"""


@pytest.mark.slow
def test_sitl_run_pid_hover_on_vision(tmp_path):
    scen = tmp_path / "vision_hover_short.toml"
    scen.write_text(SCENARIO)
    (tmp_path / "vision_hover_short.camera.toml").write_text("[camera]\nnoise_std = 3.0\n")
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "harness.cli", "run", str(scen), "--out", str(out),
         "--no-plots", "--no-progress"],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert r.returncode == 0, r.stdout + r.stderr
    assert summary["passed"]
    argv = summary["processes"]["vehicle"]["argv"]
    assert "--camera-out" in argv and "--camera-config" in argv
    rows = list(csv.DictReader((out / "controller.vision.csv").open()))
    flying = [row for row in rows if float(row["capture_s"]) > 15 and row["ok"] == "1"]
    assert len(flying) > 250  # ~30 Hz, nearly every frame a fix
    assert max(abs(float(row["err_agl_m"])) for row in flying) < 0.02
    assert max(float(row["err_lateral_m"]) for row in flying) < 0.03


@pytest.mark.slow
def test_vision_bootstrap_scenario_passes(tmp_path):
    """The hover primitive learned from W_out = 0 on vision estimates (~3 min wall)."""
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "harness.cli", "run", str(ROOT / "scenarios/vision_bootstrap.toml"),
         "--out", str(out), "--no-plots", "--no-progress"],
        cwd=ROOT, capture_output=True, text=True, timeout=1200,
    )  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert r.returncode == 0 and summary["passed"], r.stdout[-3000:] + r.stderr[-3000:]
    assert "--state-source" in summary["processes"]["controller"]["argv"]
