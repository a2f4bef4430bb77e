"""A criterion's ``description`` reaches the person reading the verdict (issue 22, item 5): on
the console's PASS/FAIL line and in summary.json next to the verdict (it was dropped)."""

from __future__ import annotations

import json
from pathlib import Path

from sitl_cli import sitl_run
from toml_text import tiny_smp_scenario

ROOT = Path(__file__).resolve().parents[1]


def test_description_on_the_verdict_line_and_in_the_summary(tmp_path):
    tail = (
        '\n[[criteria]]\nexpr = "time_to_takeoff_s(height_m=0.3) < 1"\n'
        'description = "lifts off within a second (it cannot: this one fails)"\n'
    )
    path = tmp_path / "described.toml"
    path.write_text(tiny_smp_scenario("described", 3.0, 1.0, tail=tail))
    r = sitl_run(path, tmp_path / "out", "--no-mcap", "--no-replay", timeout=120, cwd=ROOT)
    assert r.returncode == 1, r.stderr[-2000:]
    line = next(ln for ln in r.stderr.splitlines() if "time_to_takeoff_s" in ln)
    assert line.strip().startswith("FAIL")
    assert line.endswith("-- lifts off within a second (it cannot: this one fails)")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    takeoff, crashed = summary["criteria"][1], summary["criteria"][0]
    assert takeoff["description"] == "lifts off within a second (it cannot: this one fails)"
    assert takeoff["verdict"] == "fail"
    assert "description" not in crashed  # none given: none written
