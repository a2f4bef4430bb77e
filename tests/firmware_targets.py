"""The ``firmware`` tests' access to real ArduCopter / PX4 SITL (harness/runner/firmware.py):
the same launchers, but a missing firmware skips the test with the variable to set."""

from __future__ import annotations

from pathlib import Path

import pytest

from harness.runner import firmware
from harness.runner.firmware import FirmwareProcess, connect_tcp

__all__ = ["FirmwareProcess", "connect_tcp", "start_arducopter", "start_px4_sih"]


def start_arducopter(tmp: Path, speedup: float = 1.0) -> tuple[FirmwareProcess, int]:
    try:
        fw = firmware.start_arducopter(tmp, speedup=speedup)
    except firmware.FirmwareMissingError as exc:
        pytest.skip(str(exc))
    return fw, firmware.arducopter_port(3)


def start_px4_sih(tmp: Path, speed_factor: float = 1.0) -> FirmwareProcess:
    try:
        return firmware.start_px4_sih(tmp, speed_factor=speed_factor)
    except firmware.FirmwareMissingError as exc:
        pytest.skip(str(exc))
