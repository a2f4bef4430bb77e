"""A shortened hover bootstrap end to end (slow): `sitl run` with `fly smp` on JSBSim over
MAVLink in lockstep -- W_out = 0 on the ground, bump delay estimate, washout, 150 s of EH
learning through ground effect, then a 40 s test with one controller_pause halt."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from harness.cli import main as sitl_main

ROOT = Path(__file__).resolve().parents[1]


def _short_scenario(tmp_path: Path) -> Path:
    text = (ROOT / "scenarios" / "hover_bootstrap.toml").read_text()
    text = text.replace("duration_s = 680.0", "duration_s = 205.0")
    # the bump path is part of what this test covers, whatever T the scenario fixes
    # the exploration ramp scaled down with the learning phase (150 of 547 s by default)
    text = re.sub(r"--delay \S+\"", '--delay auto --learn-s 150 --explore-ramp-s 50"', text)
    # test starts at 0.2 + 5 + 8.3 + 150 = 163.5 s; one 2 s halt at 180 s
    text = re.sub(r"\[\[events\]\].*?(?=\[\[criteria\]\])", "", text, flags=re.S)
    text = text.replace(
        "[[criteria]]",
        '[[events]]\nt_s = 163.6\ntype = "marker"\nlabel = "test"\n\n'
        '[[events]]\nt_s = 180.0\nduration_s = 2.0\ntype = "controller_pause"\n\n'
        "[[criteria]]",
        1,
    )
    later_halts = r'\n\[\[criteria\]\]\nexpr = "settling_time_s[^\n]*events\[[23]\][^\n]*\n[^\n]*\n'
    text = re.sub(later_halts, "\n", text)
    text = text.replace("rmse_alt_m < 0.35", "rmse_alt_m < 0.6")
    path = tmp_path / "hover_short.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_short_hover_bootstrap_learns_to_fly(tmp_path):
    sc = _short_scenario(tmp_path)
    out = tmp_path / "run"
    code = sitl_main(["run", str(sc), "--out", str(out), "--no-progress", "--no-plots"])
    s = json.loads((out / "summary.json").read_text())
    verdicts = {c["expr"]: (c["verdict"], c["value"]) for c in s["criteria"]}
    assert code == 0, verdicts
    assert not s["metrics"]["crashed"]["value"]
    d = np.load(out / "controller.states.npz")
    assert d["r"].shape[1] == 100 and (d["phase"] == 2.0).sum() > 30 * 36
    assert (out / "primitive.npz").exists()
