"""The run's two command lines, built from a scenario: ``fly ...`` (``python -m
controllers.cli``) and ``sitl vehicle ...`` with the scenario's settings, the camera stream of
vision scenarios, the free local ports they meet on and the run's default wall-clock limit.

The in-process runner parses the same command lines, so that both ways of running a scenario
start from the same options.
"""

from __future__ import annotations

import math
import socket
import sys
from dataclasses import dataclass
from pathlib import Path

from harness.runner.outcome import LaunchError
from harness.runner.run_paths import RunPaths
from harness.scenario.schema import Scenario


@dataclass(frozen=True)
class VehicleOptions:
    """How the runner starts ``sitl vehicle`` beyond what the scenario says: a caller's choices
    that change neither the physics nor the protocol (``sitl sweep`` sets them per machine).

    ``lockstep_spin_wall_s``: the vehicle's ``--lockstep-spin`` [s of wall time] (``None``: its
    own default). ``tlog``: record ``vehicle.tlog`` (every MAVLink frame in and out); a sweep
    leaves it out, since any of its runs is reproduced bit for bit by ``sitl run --seed N``.
    """

    lockstep_spin_wall_s: float | None = None
    tlog: bool = True

    def __post_init__(self) -> None:
        spin = self.lockstep_spin_wall_s
        if spin is not None and not (isinstance(spin, int | float) and 0.0 <= spin < math.inf):
            raise ValueError(
                f"lockstep_spin_wall_s must be a finite number >= 0 or None, got {spin!r}"
            )


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port nobody uses right now (the controller binds it a moment later)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


#: the kernel's UDP socket tables (Linux): read, they tell who is bound without binding
UDP_TABLES = (Path("/proc/net/udp"), Path("/proc/net/udp6"))


def udp_port_bound(port: int, host: str = "127.0.0.1") -> bool:
    """Whether some socket is bound to UDP ``port`` now.

    Read from the kernel's socket tables where there are some: a probe that binds the port
    holds it for a moment, and a controller binding it in that moment fails with "Address
    already in use" (seen in CI). Elsewhere the bind probe is the only way to ask.
    """
    bound = _bound_in_tables(port)
    if bound is not None:
        return bound
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return True
        return False


def _bound_in_tables(port: int) -> bool | None:
    """``port`` in a local address of the UDP tables; ``None`` when they cannot be read."""
    suffix = f":{port:04X}"
    seen_a_table = False
    for table in UDP_TABLES:
        try:
            lines = table.read_text().splitlines()[1:]
        except OSError:
            continue
        seen_a_table = True
        for line in lines:
            fields = line.split()
            if len(fields) > 1 and fields[1].endswith(suffix):
                return True
    return False if seen_a_table else None


def controller_argv(
    scenario: Scenario, port: int, paths: RunPaths, python: str = sys.executable, log: bool = True
) -> list[str]:
    """The controller command line: ``fly ...`` becomes ``python -m controllers.cli ...``,
    ``sitl ...`` (``sitl gcs``) ``python -m harness.cli ...`` (``log=False``: no ``--log``, no
    controller.csv, as the Gymnasium env runs by default)."""
    cmd = list(scenario.controller.command)
    if cmd[0] == "fly":
        cmd = [python, "-m", "controllers.cli", *cmd[1:]]
    elif cmd[0] == "sitl":
        cmd = [python, "-m", "harness.cli", *cmd[1:]]
    cmd += [
        "--connect", f"udpin://127.0.0.1:{port}",
        *(("--log", str(paths.controller_csv)) if log else ()),
        # the vehicle ends the run; the controller must not land before it does
        "--duration", f"{scenario.duration_s + 5.0:g}",
    ]  # fmt: skip
    if scenario.controller.schedule_flag:
        cmd += [scenario.controller.schedule_flag, str(paths.setpoints_json)]
    return cmd


def vehicle_argv(
    scenario: Scenario,
    port: int,
    paths: RunPaths,
    seed: int,
    python: str = sys.executable,
    prefix: list[str] | None = None,
    options: VehicleOptions | None = None,
    truth_csv: bool = True,
) -> list[str]:
    """``sitl vehicle`` with the scenario's settings and the runner's ``options`` (``prefix``
    replaces ``python -m harness.cli vehicle``, for tests with a stand-in vehicle;
    ``truth_csv=False``: no truth.csv, as the Gymnasium env runs by default)."""
    v = scenario.vehicle
    options = options or VehicleOptions()
    cmd = [
        *(prefix or [python, "-m", "harness.cli", "vehicle"]),
        "--aircraft", v.aircraft,
        "--clock", v.clock,
        "--seed", str(seed),
        "--physics-hz", f"{v.physics_hz:g}",
        "--control-hz", f"{v.control_hz:g}",
        "--mavlink", f"udpout://127.0.0.1:{port}",
        "--duration", f"{scenario.duration_s:g}",
        *(("--truth-csv", str(paths.truth_csv)) if truth_csv else ()),
        *(("--tlog", str(paths.tlog)) if options.tlog else ()),
        "--progress",
    ]  # fmt: skip
    if v.clock == "lockstep":
        # hold tick 0 for the controller (deterministic from the start); free-running phases
        # (controller lost) as fast as possible
        cmd += ["--lockstep-start", "wait", "--speed", "0"]
        if options.lockstep_spin_wall_s is not None:
            cmd += ["--lockstep-spin", f"{options.lockstep_spin_wall_s:g}"]
    else:
        cmd += ["--speed", f"{v.speed:g}"]
    if v.noise_free:
        cmd.append("--noise-free")
    if v.flavor != "px4":
        # only our run's private link: no ArduCopter-SITL default TCP 5760 (runs side by side)
        cmd += ["--flavor", v.flavor, "--no-default-link"]
    for name, value in v.params.items():
        cmd += ["--param", f"{name}={value:g}"]
    if any(e.handled_by == "vehicle" for e in scenario.events):
        if scenario.path is None:  # the vehicle reads its events from the file
            raise LaunchError(
                f"scenario {scenario.name!r} has vehicle-executed events but no file path: "
                "load it with load_scenario(PATH) so `sitl vehicle --scenario` can read them"
            )
        cmd += ["--scenario", str(scenario.path)]
    return cmd


def default_timeout_s(scenario: Scenario) -> float:
    if scenario.timeout_wall_s is not None:
        return scenario.timeout_wall_s
    if scenario.vehicle.clock == "lockstep":
        return 60.0 + scenario.duration_s
    return 60.0 + 1.5 * scenario.duration_s / scenario.vehicle.speed


def add_camera_stream(
    scenario: Scenario, ctl_argv: list[str], veh_argv: list[str], avoid_port: int
) -> int | None:
    """Vision scenarios (``--state-source vision`` in the controller command, no ``--camera``):
    a free port for the simulated camera's stream, ``--camera udpin://`` for the controller,
    ``--camera-out udpout://`` for the vehicle, and ``NAME.camera.toml`` beside the scenario
    file as ``--camera-config`` if it exists. Returns the camera port."""
    cmd = list(scenario.controller.command)
    vision = "--state-source=vision" in cmd or any(
        cmd[i] == "--state-source" and cmd[i + 1] == "vision" for i in range(len(cmd) - 1)
    )
    if not vision or any(a == "--camera" or a.startswith("--camera=") for a in cmd):
        return None
    cam_port = free_udp_port()
    while cam_port == avoid_port:
        cam_port = free_udp_port()
    ctl_argv += ["--camera", f"udpin://127.0.0.1:{cam_port}"]
    veh_argv += ["--camera-out", f"udpout://127.0.0.1:{cam_port}"]
    if scenario.path is not None:
        side = Path(scenario.path).with_suffix(".camera.toml")
        if side.is_file():
            veh_argv += ["--camera-config", str(side)]
    return cam_port
