"""``fly`` on real firmware, with only ``--connect`` changed (and ``--allow-param-write`` for
ArduPilot, as its users expect): it holds 2.0 m within 0.15 m for 60 s after settling and lands
with exit 0, the firmware alive throughout. Marked ``firmware``: skipped with the variable to
set where the binaries are absent (CI). The flight is benchmarks/bench_real_firmware.py's, run
as a user would run it; our vehicle's side of the comparison is in the default suite."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from harness.runner import firmware

ROOT = Path(__file__).resolve().parents[1]


def _fly_hover(target: str, tmp_path: Path, policy: str = "pid", duration_s: float = 100.0):
    out = tmp_path / "result.json"
    r = subprocess.run(
        [sys.executable, "benchmarks/bench_real_firmware.py", "--targets", target,
         "--policy", policy, "--duration", f"{duration_s:g}", "--json", str(out),
         "--keep", str(tmp_path / "logs")],
        cwd=ROOT, capture_output=True, text=True, timeout=1800,
    )  # fmt: skip
    results = json.loads(out.read_text()) if out.is_file() else []
    assert results, r.stdout[-3000:] + r.stderr[-3000:]
    return results[0], r.stdout


def _require(check) -> None:
    try:
        check()
    except firmware.FirmwareMissingError as exc:
        pytest.skip(str(exc))


@pytest.mark.parametrize(
    "target",
    [
        "sitl-px4",
        pytest.param("arducopter", marks=pytest.mark.firmware),
        pytest.param("px4-sih", marks=pytest.mark.firmware),
    ],
)
def test_fly_pid_holds_2m(target, tmp_path):
    if target == "arducopter":
        _require(firmware.arducopter_paths)
    elif target == "px4-sih":
        _require(firmware.px4_tree)
    res, out = _fly_hover(target, tmp_path)
    assert res["firmware_alive"], res["note"]
    assert res["fly_exit"] == 0, out
    assert res["held"], (res, out)
