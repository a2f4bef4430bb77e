"""Real autopilot firmware for the ``firmware`` tests: ArduCopter SITL and PX4 SITL (SIH).

Built outside the repository by ``tools/firmware/build-arducopter`` and
``tools/firmware/build-px4`` (docs/real-firmware.md) and found through environment variables:

- ``SMP_SITL_ARDUCOPTER``: the ``arducopter`` binary (``build/sitl/bin/arducopter``); its
  defaults file is taken from ``SMP_SITL_ARDUCOPTER_PARM``, else from the source tree the binary
  was built in (``Tools/autotest/default_params/copter.parm``);
- ``SMP_SITL_PX4_DIR``: the PX4 source tree holding ``build/px4_sitl_default``.

Without them the tests skip with that reason (CI has no firmware and cannot fetch it). Each
firmware runs in a fresh temporary directory, so no test sees another's parameters or EEPROM.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

ARDUCOPTER_ENV = "SMP_SITL_ARDUCOPTER"
PX4_ENV = "SMP_SITL_PX4_DIR"


def arducopter_paths() -> tuple[Path, Path]:
    """(binary, defaults file), or skip the test saying which variable to set."""
    binary = os.environ.get(ARDUCOPTER_ENV)
    if not binary or not Path(binary).is_file():
        pytest.skip(
            f"needs real ArduCopter SITL: set {ARDUCOPTER_ENV} to the arducopter binary "
            "(tools/firmware/build-arducopter builds it; docs/real-firmware.md)"
        )
    binary_path = Path(binary).resolve()
    parm = os.environ.get(f"{ARDUCOPTER_ENV}_PARM")
    if parm:
        parm_path = Path(parm)
    else:  # .../build/sitl/bin/arducopter -> the source tree's copter defaults
        parm_path = binary_path.parents[3] / "Tools/autotest/default_params/copter.parm"
    if not parm_path.is_file():
        pytest.skip(f"ArduCopter defaults file not found: {parm_path} (set {ARDUCOPTER_ENV}_PARM)")
    return binary_path, parm_path


def px4_tree() -> Path:
    """The PX4 tree with a built ``px4_sitl_default``, or skip the test."""
    tree = os.environ.get(PX4_ENV)
    if not tree or not (Path(tree) / "build/px4_sitl_default/bin/px4").is_file():
        pytest.skip(
            f"needs real PX4 SITL: set {PX4_ENV} to a PX4 tree with build/px4_sitl_default "
            "(tools/firmware/build-px4 builds it; docs/real-firmware.md)"
        )
    return Path(tree).resolve()


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


class FirmwareProcess:
    """A firmware subprocess in its own temporary directory, its output kept in a file."""

    def __init__(self, cmd: list[str], cwd: Path, env: dict[str, str] | None = None) -> None:
        self.cwd = cwd
        self.log_path = cwd / "firmware.out"
        self._log = open(self.log_path, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            cmd, cwd=cwd, env={**os.environ, **(env or {})}, stdin=subprocess.DEVNULL,
            stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self) -> None:
        if self.alive():
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        self._log.close()


def start_arducopter(tmp: Path, speedup: float = 5.0, instance: int = 3) -> tuple[FirmwareProcess, int]:
    """ArduCopter SITL (quad model) with its copter defaults; returns it and its SERIAL0 TCP
    port (5760 + 10 * instance: an instance other than 0 leaves 5760 to a user's SITL)."""
    binary, parm = arducopter_paths()
    port = 5760 + 10 * instance
    if not _port_free(port):
        pytest.skip(f"TCP port {port} is in use (another ArduCopter SITL instance {instance}?)")
    fw = FirmwareProcess(
        [str(binary), "--model", "quad", "--speedup", f"{speedup:g}", "--defaults", str(parm),
         f"-I{instance}", "-w"],
        tmp,
    )  # fmt: skip
    return fw, port


def start_px4_sih(tmp: Path, speed_factor: float = 1.0) -> FirmwareProcess:
    """PX4 SITL with the SIH quadrotor, headless; it sends to UDP 127.0.0.1:14540 and :14550."""
    tree = px4_tree()
    build = tree / "build/px4_sitl_default"
    work = tmp / "px4"
    work.mkdir()
    return FirmwareProcess(
        [str(build / "bin/px4"), "-d", "-i", "0", "-w", str(work), str(build / "etc")],
        tmp,
        env={"PX4_SIM_MODEL": "sihsim_quadx", "PX4_SIM_SPEED_FACTOR": f"{speed_factor:g}",
             "HEADLESS": "1"},
    )  # fmt: skip


def connect_tcp(port: int, proc_alive, timeout_s: float = 30.0, source_system: int = 255):
    """A pymavlink TCP client (a GCS: system 255) once ``port`` accepts; retries meanwhile."""
    from pymavlink import mavutil

    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return mavutil.mavlink_connection(
                f"tcp:127.0.0.1:{port}", source_system=source_system, source_component=190,
                retries=0,
            )  # fmt: skip
        except OSError:
            if time.monotonic() > deadline or not proc_alive():
                raise
            time.sleep(0.2)
