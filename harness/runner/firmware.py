"""Real autopilot firmware as a comparison target: ArduCopter SITL and PX4 SITL (SIH).

Real firmware is the reference for autopilot behaviour, so the ``firmware`` tests and
``benchmarks/bench_real_firmware.py`` fly the same ``fly`` against it and against ``sitl
vehicle``. The binaries are built outside the repository (``tools/firmware/build-arducopter``,
``tools/firmware/build-px4``, docs/real-firmware.md) and found through environment variables:

- ``SMP_SITL_ARDUCOPTER``: the ``arducopter`` binary (``build/sitl/bin/arducopter``); its
  defaults file is ``SMP_SITL_ARDUCOPTER_PARM``, else the source tree's
  ``Tools/autotest/default_params/copter.parm`` beside the build;
- ``SMP_SITL_PX4_DIR``: the PX4 source tree holding ``build/px4_sitl_default``.

Each firmware runs in a fresh directory (no parameters or EEPROM from an earlier run) in its own
process group, its output kept in ``firmware.out`` there.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

ARDUCOPTER_ENV = "SMP_SITL_ARDUCOPTER"
PX4_ENV = "SMP_SITL_PX4_DIR"


class FirmwareMissingError(RuntimeError):
    """The environment does not point at a built firmware (the message says what to set)."""


def arducopter_paths() -> tuple[Path, Path]:
    """(binary, defaults file) of ArduCopter SITL, or :class:`FirmwareMissingError`."""
    binary = os.environ.get(ARDUCOPTER_ENV)
    if not binary or not Path(binary).is_file():
        raise FirmwareMissingError(
            f"needs real ArduCopter SITL: set {ARDUCOPTER_ENV} to the arducopter binary "
            "(tools/firmware/build-arducopter builds it; docs/real-firmware.md)"
        )
    binary_path = Path(binary).resolve()
    parm = os.environ.get(f"{ARDUCOPTER_ENV}_PARM")
    # .../build/sitl/bin/arducopter -> the source tree's copter defaults
    default = binary_path.parents[3] / "Tools/autotest/default_params/copter.parm"
    parm_path = Path(parm) if parm else default
    if not parm_path.is_file():
        raise FirmwareMissingError(
            f"ArduCopter defaults file not found: {parm_path} (set {ARDUCOPTER_ENV}_PARM)"
        )
    return binary_path, parm_path


def px4_tree() -> Path:
    """The PX4 tree with a built ``px4_sitl_default``, or :class:`FirmwareMissingError`."""
    tree = os.environ.get(PX4_ENV)
    if not tree or not (Path(tree) / "build/px4_sitl_default/bin/px4").is_file():
        raise FirmwareMissingError(
            f"needs real PX4 SITL: set {PX4_ENV} to a PX4 tree with build/px4_sitl_default "
            "(tools/firmware/build-px4 builds it; docs/real-firmware.md)"
        )
    return Path(tree).resolve()


class FirmwareProcess:
    """A firmware subprocess in its own directory and process group, output in a file."""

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

    def __enter__(self) -> FirmwareProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def arducopter_port(instance: int) -> int:
    """SERIAL0's TCP port of ArduCopter SITL instance ``-I instance``."""
    return 5760 + 10 * instance


def start_arducopter(workdir: Path, speedup: float = 1.0, instance: int = 3) -> FirmwareProcess:
    """ArduCopter SITL (quad model, copter defaults), SERIAL0 on :func:`arducopter_port`
    (an instance other than 0 leaves 5760 to a user's own SITL). It waits for a TCP client."""
    binary, parm = arducopter_paths()
    return FirmwareProcess(
        [str(binary), "--model", "quad", "--speedup", f"{speedup:g}", "--defaults", str(parm),
         f"-I{instance}", "-w"],
        workdir,
    )  # fmt: skip


def start_px4_sih(workdir: Path, speed_factor: float = 1.0) -> FirmwareProcess:
    """PX4 SITL with the SIH quadrotor, headless; it sends to UDP 127.0.0.1:14540 and :14550."""
    build = px4_tree() / "build/px4_sitl_default"
    rootfs = workdir / "px4"
    rootfs.mkdir(exist_ok=True)
    return FirmwareProcess(
        [str(build / "bin/px4"), "-d", "-i", "0", "-w", str(rootfs), str(build / "etc")],
        workdir,
        env={"PX4_SIM_MODEL": "sihsim_quadx", "PX4_SIM_SPEED_FACTOR": f"{speed_factor:g}",
             "HEADLESS": "1"},
    )  # fmt: skip


def connect_tcp(port: int, alive, timeout_s: float = 30.0, source_system: int = 255):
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
            if time.monotonic() > deadline or not alive():
                raise
            time.sleep(0.2)
