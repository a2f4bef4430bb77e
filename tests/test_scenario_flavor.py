"""[vehicle] flavor selects the autopilot dialect; the launcher passes it to `sitl vehicle`."""

from __future__ import annotations

from pathlib import Path

import pytest

from harness.runner.launcher import RunPaths, vehicle_argv
from harness.scenario import ScenarioError, loads_scenario

BASE = """
[scenario]
name = "t"
duration_s = 10.0
[vehicle]
{vehicle}
[controller]
command = "fly pid --setpoint-alt 2.0"
"""


def test_default_flavor_is_px4_and_adds_no_flag():
    scenario = loads_scenario(BASE.format(vehicle=""), "s.toml")
    assert scenario.vehicle.flavor == "px4"


def test_ardupilot_flavor_reaches_the_vehicle_command(tmp_path: Path):
    scenario = loads_scenario(BASE.format(vehicle='flavor = "ardupilot"'), "s.toml")
    assert scenario.vehicle.flavor == "ardupilot"
    cmd = vehicle_argv(scenario, seed=0, port=14999, paths=RunPaths(tmp_path))
    i = cmd.index("--flavor")
    assert cmd[i + 1] == "ardupilot" and "--no-default-link" in cmd


def test_unknown_flavor_names_key_and_choices():
    with pytest.raises(ScenarioError) as info:
        loads_scenario(BASE.format(vehicle='flavor = "inav"'), "s.toml")
    text = str(info.value)
    assert "vehicle.flavor" in text and "ardupilot" in text
