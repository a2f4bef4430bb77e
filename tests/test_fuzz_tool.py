"""The fuzzer, ``python -m tools.fuzz``, against real vehicles (issue 17, items 8 and 9).

Random valid-CRC packets with hostile field values over every message of the common and
ardupilotmega dialects: zero tracebacks, the vehicle alive and at >= 0.9 of its unfuzzed
sim/wall, rejections counted and answered. A short seed per flavour in the default suite, 20 000
packets per flavour in the slow one.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from mavpeer import REPO


def _fuzz(tmp_path, flavor: str, seed: int, packets: int) -> dict:
    out = tmp_path / f"fuzz-{flavor}-{seed}.json"
    cmd = [
        sys.executable, "-m", "tools.fuzz", "--seed", str(seed), "--packets", str(packets),
        "--flavor", flavor, "--json", str(out),
    ]  # fmt: skip
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert out.exists(), proc.stdout + proc.stderr
    report = json.loads(out.read_text())
    assert proc.returncode == (0 if report["ok"] else 1)
    print(proc.stdout)
    return report


def _assert_robust(report: dict, packets: int) -> None:
    assert report["packets_sent"] == packets
    assert report["tracebacks"] == 0, "\n".join(report["traceback_text"])
    assert report["counters"].get("handler_errors", 0) == 0
    assert report["exit_code"] == 0 and report["alive_after"]
    assert report["ratio"] >= 0.9, (report["unfuzzed_ratio"], report["fuzzed_ratio"])
    # refused input is counted and answered
    assert report["answers"].get("COMMAND_ACK", 0) > 0
    assert report["counters"].get("commands_denied", 0) > 0
    assert report["ok"], report["failures"]


@pytest.mark.parametrize(("flavor", "seed"), [("px4", 2), ("ardupilot", 3)])
def test_fuzz_short_seed(tmp_path, flavor, seed):
    """1000 packets (seed 2 raised twice in GET_MESSAGE_INTERVAL before the fix, seed 3 once)."""
    _assert_robust(_fuzz(tmp_path, flavor, seed, 1000), 1000)


@pytest.mark.slow
@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
def test_fuzz_20000_packets(tmp_path, flavor):
    report = _fuzz(tmp_path, flavor, 17, 20_000)
    _assert_robust(report, 20_000)
    assert report["answers"].get("PARAM_VALUE", 0) > 0
    assert report["answers"].get("MISSION_ACK", 0) > 0
    assert report["counters"].get("params_rejected", 0) > 0
    assert report["counters"].get("mission_refused", 0) > 0
