"""Runner-executed events against the real processes: controller_stop (SIGSTOP/SIGCONT) in a
realtime run, where a frozen controller process means a silent link for the vehicle."""

from __future__ import annotations

import json

from sitl_cli import sitl_run

from harness.scenario.metrics import mode_names, read_csv_columns

SCENARIO = """
[scenario]
name = "stop_rt"
duration_s = 14.0
[vehicle]
clock = "realtime"
speed = 2.0
noise_free = true
[controller]
command = "fly pid --setpoint-alt 2.0"
[[events]]
t_s = 6.0
duration_s = 3.0
type = "controller_stop"
label = "SIGSTOP"
[[criteria]]
expr = "failsafe_triggered over [events[0].start, end]"
[[criteria]]
expr = "not crashed"
"""


def test_controller_stop_freezes_the_process_in_realtime(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    out = tmp_path / "run"
    proc = sitl_run(path, out, "--no-plots", timeout=200, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    fired = [(e["type"], e["phase"], e["fired_at_s"]) for e in summary["fired_events"]]
    assert [f[:2] for f in fired] == [("controller_stop", "start"), ("controller_stop", "end")]
    assert 6.0 <= fired[0][2] < 7.5 and 9.0 <= fired[1][2] < 10.5
    truth = read_csv_columns(out / "truth.csv")
    t, sig = truth["time_s"], truth["offboard_signal"]
    modes = mode_names(truth["mode"])
    assert sig[(t > 3) & (t < 6)].min() == 1
    lost = t[(t > 6) & (sig == 0)]
    assert lost.size and lost[0] < fired[0][2] + 1.5  # COM_OF_LOSS_T after the freeze
    assert "HOLD" in set(modes[t > lost[0]])  # PX4's default offboard-loss action
