"""controller_pause: the vehicle holds the last command for duration_s, lockstep keeps running."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from sitl_cli import sitl_run

from harness.scenario.metrics import read_csv_columns

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = """
[scenario]
name = "pause_test"
seed = 3
duration_s = 20.0

[vehicle]
clock = "lockstep"

[controller]
command = "fly pid --setpoint-alt 2.0"

[[events]]
t_s = 10.0
duration_s = 3.0
type = "controller_pause"
label = "pause"

[[criteria]]
expr = "not crashed"
"""


def run_scenario(tmp_path: Path, text: str, name: str = "s") -> tuple[int, Path, str]:
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    out = tmp_path / f"run-{name}"
    proc = sitl_run(path, out, "--no-plots", timeout=240, cwd=tmp_path)
    return proc.returncode, out, proc.stderr


def _vehicle_end_line(out: Path) -> str:
    """The vehicle's last log line (sim/wall time, lockstep timeouts): context for a failure."""
    log = out / "vehicle.log"
    lines = log.read_text().splitlines() if log.exists() else []
    return lines[-1] if lines else "(no vehicle.log)"


def test_controller_pause_holds_the_last_command(tmp_path):
    rc, out, err = run_scenario(tmp_path, SCENARIO)
    assert rc == 0, f"{err}\n{_vehicle_end_line(out)}"
    truth = read_csv_columns(out / "truth.csv")
    t = truth["time_s"]
    events = list(truth["event"])
    i0 = next(i for i, e in enumerate(events) if "pause:start" in str(e))
    i1 = next(i for i, e in enumerate(events) if "pause:end" in str(e))
    assert abs(t[i0] - 10.0) < 0.03 and abs(t[i1] - 13.0) < 0.03, (t[i0], t[i1])
    for col in ("thrust_cmd_norm", "roll_cmd_rad", "pitch_cmd_rad"):
        held = truth[col][i0:i1]
        # the held command is the one of the tick before the pause
        moved = np.flatnonzero(held != truth[col][i0 - 1])
        assert moved.size == 0, (
            f"{col}: held {truth[col][i0 - 1]!r} from t={t[i0 - 1]:.3f} s, but at "
            f"t={t[i0 + moved[0]]:.3f} s it is {held[moved[0]]!r}; {_vehicle_end_line(out)}"
        )
        # with sensor noise the PID's command moves every tick outside the pause
        after = truth[col][i1 : i1 + 36]
        assert np.ptp(after) > 0, f"{col} constant {after[0]!r} after the pause"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["passed"]
    # the offboard signal stayed alive (setpoints still arrive), no failsafe
    assert "failsafe" not in "".join(str(e) for e in events)
