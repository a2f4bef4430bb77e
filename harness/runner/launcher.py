"""Start the controller and the vehicle as two processes, watch them, stop them.

The controller is started first (it binds ``udpin://127.0.0.1:PORT``), then the vehicle
(``udpout://`` to that port). The vehicle ends the run by exiting after ``--duration`` sim
seconds; the controller is then stopped (SIGINT, then SIGTERM, then SIGKILL, with grace).
Timeline events handled by the runner (``controller_kill``, ``controller_stop``) fire when the
vehicle's ``progress t_s=...`` lines reach their time. A :class:`StopRequest` (``sitl run`` sets
it on SIGINT/SIGTERM/SIGHUP) ends the run early the way the vehicle's own end does, so the data
up to the stop is kept.

This module never imports the controller package: it runs ``python -m controllers.cli``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from harness.runner.console import RunConsole
from harness.runner.forkserver import ForkedProcess, ForkServer, child_env
from harness.scenario.schema import Event, Scenario

#: a run's process: exec'd (``sitl run``) or forked by a :class:`ForkServer` (``sitl sweep``)
Process = subprocess.Popen | ForkedProcess

PROGRESS_RE = re.compile(
    r"^progress t_s=([-+0-9.eE]+) rtf=([-+0-9.eEinfa]+)(?: agl_m=([-+0-9.eEinfa]+))?\s*$"
)
#: the vehicle prints a progress line every this many seconds of simulation time
PROGRESS_PERIOD_S = 1.0
SIGNALS = {"KILL": signal.SIGKILL, "TERM": signal.SIGTERM, "INT": signal.SIGINT}


@dataclass(frozen=True)
class RunPaths:
    out_dir: Path

    @property
    def truth_csv(self) -> Path:
        return self.out_dir / "truth.csv"

    @property
    def step_latency_csv(self) -> Path:
        """Written by the vehicle beside truth.csv in lockstep runs (harness/events/engine.py)."""
        return self.truth_csv.with_name("step_latency.csv")

    @property
    def controller_csv(self) -> Path:
        return self.out_dir / "controller.csv"

    @property
    def tlog(self) -> Path:
        return self.out_dir / "vehicle.tlog"

    @property
    def vehicle_log(self) -> Path:
        return self.out_dir / "vehicle.log"

    @property
    def controller_log(self) -> Path:
        return self.out_dir / "controller.log"

    @property
    def setpoints_json(self) -> Path:
        return self.out_dir / "setpoints.json"

    @property
    def summary_json(self) -> Path:
        return self.out_dir / "summary.json"

    @property
    def plots_dir(self) -> Path:
        return self.out_dir / "plots"

    @property
    def mcap(self) -> Path:
        """Written after the run from its logs (harness/runner/mcap_log.py)."""
        return self.out_dir / "run.mcap"

    @property
    def replay_html(self) -> Path:
        """Written after the run from its logs (harness/runner/replay.py)."""
        return self.out_dir / "replay.html"


@dataclass
class ProcessOutcome:
    name: str
    argv: list[str]
    pid: int | None = None
    returncode: int | None = None
    stopped_by: str | None = None  # None (exited by itself), "runner", "event", "timeout"
    failed: bool = False
    note: str = ""
    last_line: str = ""
    """The last line the process printed, kept when it failed: its own verdict (``fly: done
    (FAILED): SAFETY: ...``) or an exception's, without opening the log."""

    def to_json(self) -> dict[str, Any]:
        return {
            "argv": self.argv,
            "pid": self.pid,
            "exit_code": self.returncode,
            "stopped_by": self.stopped_by,
            "failed": self.failed,
            **({"note": self.note} if self.note else {}),
            **({"last_line": self.last_line} if self.last_line else {}),
        }


@dataclass
class LaunchResult:
    controller: ProcessOutcome
    vehicle: ProcessOutcome
    port: int
    wall_time_s: float = 0.0
    sim_time_s: float = 0.0
    vehicle_rtf: float | None = None
    timed_out: bool = False
    stopped_by_signal: str | None = None
    """The signal (``"SIGTERM"``) on which the runner ended the run before its end, if any."""
    fired_events: list[dict[str, Any]] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures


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


class StopRequest:
    """A request to end a run before its scenario's end, set from a signal handler.

    Only a flag: the launcher polls it in its loop and stops the vehicle as its own end does
    (SIGINT: it closes truth.csv and sends its POWEROFF heartbeat, on which ``fly`` ends), so the
    partial logs are complete up to the stop and the run can be judged incomplete.
    """

    def __init__(self) -> None:
        self.signal_name: str | None = None

    def request(self, signal_name: str) -> None:
        if self.signal_name is None:
            self.signal_name = signal_name

    @property
    def requested(self) -> bool:
        return self.signal_name is not None


class LaunchError(Exception):
    """The run could not be started (e.g. the controller never bound its port)."""


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port nobody uses right now (the controller binds it a moment later)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def udp_port_bound(port: int, host: str = "127.0.0.1") -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return True
        return False


def controller_argv(
    scenario: Scenario, port: int, paths: RunPaths, python: str = sys.executable
) -> list[str]:
    """The controller command line: ``fly ...`` becomes ``python -m controllers.cli ...``."""
    cmd = list(scenario.controller.command)
    if cmd[0] == "fly":
        cmd = [python, "-m", "controllers.cli", *cmd[1:]]
    cmd += [
        "--connect", f"udpin://127.0.0.1:{port}",
        "--log", str(paths.controller_csv),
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
) -> list[str]:
    """``sitl vehicle`` with the scenario's settings and the runner's ``options`` (``prefix``
    replaces ``python -m harness.cli vehicle``, for tests with a stand-in vehicle)."""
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
        "--truth-csv", str(paths.truth_csv),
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


def _stop(proc: Process, grace_s: float) -> str | None:
    """SIGINT, then SIGTERM, then SIGKILL; returns the last signal needed (None if it exited)."""
    if proc.poll() is not None:
        return None
    used = None
    for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 5.0)):
        try:
            proc.send_signal(signal.SIGCONT)  # a stopped process cannot handle anything else
            proc.send_signal(sig)
        except ProcessLookupError:
            return used
        used = sig.name
        try:
            proc.wait(wait_s)
            return used
        except subprocess.TimeoutExpired:
            continue
    return used


def _start(
    argv: list[str],
    forkserver: ForkServer | None,
    *,
    env: dict[str, str],
    stdout: Any,
    stderr: Any,
    text: bool = False,
) -> Process:
    """One run process, in its own session, stdin from /dev/null: forked by ``forkserver`` when
    it can, else exec'd."""
    if forkserver is not None and forkserver.accepts(argv):
        return forkserver.spawn(argv, env=env, stdout=stdout, stderr=stderr, text=text)
    return subprocess.Popen(
        argv, stdout=stdout, stderr=stderr, stdin=subprocess.DEVNULL, env=env, text=text,
        bufsize=1 if text else -1, start_new_session=True,
    )  # fmt: skip


class _Reader(threading.Thread):
    """Reads the vehicle's stdout: progress lines into a queue, everything into the log."""

    def __init__(self, stream: IO[str], log: IO[str], out: queue.Queue) -> None:
        super().__init__(daemon=True)
        self.stream, self.log, self.out = stream, log, out

    def run(self) -> None:
        for line in self.stream:
            m = PROGRESS_RE.match(line)
            if m:
                with contextlib.suppress(ValueError):
                    agl = None if m.group(3) is None else float(m.group(3))
                    self.out.put((float(m.group(1)), float(m.group(2)), agl))
            self.log.write(line)
        self.log.flush()


ProgressHook = Callable[[float, "RunHandles"], None]


@dataclass
class RunHandles:
    """What a progress hook may touch (tests use it to kill the controller mid-flight)."""

    controller: Process
    vehicle: Process
    paths: RunPaths


def launch(
    scenario: Scenario,
    paths: RunPaths,
    *,
    seed: int,
    timeout_wall_s: float | None = None,
    progress: bool = True,
    on_progress: ProgressHook | None = None,
    python: str = sys.executable,
    bind_timeout_s: float = 30.0,
    stop_grace_s: float = 1.0,
    vehicle_prefix: list[str] | None = None,
    stall_wall_s: float = 10.0,
    vehicle_options: VehicleOptions | None = None,
    controller_exit_grace_s: float = 2.0,
    forkserver: ForkServer | None = None,
    stop: StopRequest | None = None,
) -> LaunchResult:
    """Run both processes to completion; never raises for process failures (see ``failures``).

    After the vehicle's normal end the controller has ``controller_exit_grace_s`` of wall time to
    exit by itself (``fly`` does on the vehicle's POWEROFF heartbeat) before SIGINT.

    ``vehicle_options``: :class:`VehicleOptions` (``None``: the defaults). ``forkserver``: fork
    both processes from it instead of exec'ing them (same argv, same processes; a hover_bootstrap
    run took ~17 % less wall time, see :mod:`harness.runner.forkserver`); argv it cannot fork are
    exec'd. ``stop``: once requested, the run ends early (``result.stopped_by_signal``); process
    exits that follow it are its consequence, not failures.
    """
    stop = stop or StopRequest()
    paths.out_dir.mkdir(parents=True, exist_ok=True)
    if scenario.controller.schedule_flag:
        paths.setpoints_json.write_text(
            json.dumps({"setpoints": scenario.setpoints.to_json()}, indent=2) + "\n"
        )
    timeout = default_timeout_s(scenario) if timeout_wall_s is None else timeout_wall_s
    env = child_env()
    env["SITL_SEED"] = str(seed)  # the run's seed, for controllers that draw their own (fly smp)
    port = free_udp_port()
    ctl = ProcessOutcome("controller", controller_argv(scenario, port, paths, python))
    veh = ProcessOutcome(
        "vehicle",
        vehicle_argv(scenario, port, paths, seed, python, vehicle_prefix, vehicle_options),
    )
    add_camera_stream(scenario, ctl.argv, veh.argv, avoid_port=port)
    result = LaunchResult(ctl, veh, port)
    wall_start = time.perf_counter()

    ctl_log = open(paths.controller_log, "w", encoding="utf-8")  # noqa: SIM115
    veh_log = open(paths.vehicle_log, "w", encoding="utf-8", buffering=1)  # noqa: SIM115
    cproc: Process | None = None
    vproc: Process | None = None
    bar = None
    try:
        try:
            cproc = _start(ctl.argv, forkserver, env=env, stdout=ctl_log, stderr=subprocess.STDOUT)
        except OSError as exc:
            raise LaunchError(f"cannot start the controller {ctl.argv[0]}: {exc}") from None
        ctl.pid = cproc.pid
        deadline = time.monotonic() + bind_timeout_s
        while not udp_port_bound(port):
            if stop.requested:
                result.stopped_by_signal = stop.signal_name
                _stop(cproc, stop_grace_s)
                ctl.returncode, ctl.stopped_by = cproc.returncode, "runner"
                return result
            if cproc.poll() is not None:
                ctl.returncode = cproc.returncode
                ctl.failed = True
                ctl.note = "exited before binding its MAVLink port"
                result.failures.append(
                    f"controller exited with code {cproc.returncode} before it listened on "
                    f"udp port {port} (see {paths.controller_log})"
                )
                return result
            if time.monotonic() > deadline:
                _stop(cproc, 1.0)
                ctl.returncode, ctl.stopped_by, ctl.failed = cproc.returncode, "timeout", True
                result.failures.append(
                    f"controller did not bind udp port {port} within {bind_timeout_s:g} s"
                )
                return result
            time.sleep(0.01)

        try:
            vproc = _start(
                veh.argv, forkserver, env=env, stdout=subprocess.PIPE, stderr=veh_log, text=True
            )
        except OSError as exc:
            raise LaunchError(f"cannot start the vehicle: {exc}") from None
        veh.pid = vproc.pid
        assert vproc.stdout is not None
        progress_q: queue.Queue = queue.Queue()
        reader = _Reader(vproc.stdout, veh_log, progress_q)
        reader.start()

        if progress:
            bar = RunConsole(scenario.name, scenario.duration_s, paths.controller_log)
        handles = RunHandles(cproc, vproc, paths)
        pending: list[tuple[float, str, Event]] = []
        for e in scenario.events:
            if e.handled_by == "runner":
                pending.append((e.t_s, "start", e))
                if e.end_s > e.t_s:
                    pending.append((e.end_s, "end", e))
        pending.sort(key=lambda x: x[0])
        controller_event_exit = False
        # the runner's sim time when it saw the controller exit (None: still running)
        controller_exit_s: float | None = None
        # a controller that gives up after the vehicle cut the link (link_outage) does what a
        # controller should: its exit is expected, not a process failure
        link_cut_s = min(
            (e.t_s for e in scenario.events
             if e.type == "link_outage" and e.params.get("direction") != "to_vehicle"),
            default=float("inf"),
        )  # fmt: skip
        stalled = False
        last_progress_wall = time.perf_counter()

        while True:
            try:
                t_s, rtf, agl_m = progress_q.get(timeout=0.05)
            except queue.Empty:
                t_s = None
            if t_s is not None:
                result.sim_time_s, result.vehicle_rtf = t_s, rtf
                last_progress_wall = time.perf_counter()
                if bar is not None:
                    bar.update(t_s, rtf, agl_m)
                while pending and pending[0][0] <= t_s + 1e-9:
                    _, phase, ev = pending.pop(0)
                    controller_event_exit |= _fire(ev, phase, cproc, t_s, result)
                if on_progress is not None:
                    on_progress(t_s, handles)
            if stop.requested and vproc.poll() is None:
                # as at the vehicle's own end: SIGINT, it finishes the tick, closes truth.csv and
                # sends POWEROFF, on which the controller ends its session
                result.stopped_by_signal = stop.signal_name
                stopped_at_s = result.sim_time_s
                veh.stopped_by = "runner"
                veh.note = f"stopped at about t={stopped_at_s:.1f} s sim on {stop.signal_name}"
                said = (
                    f"sitl run: {stop.signal_name}: stopping the run at about t={stopped_at_s:.1f}"
                    " s sim, keeping its data (send it again to abort at once)"
                )
                (bar.write if bar is not None else print)(said, file=sys.stderr)
                _stop(vproc, stop_grace_s)
                break
            if controller_exit_s is None and cproc.poll() is not None:
                # classified once the vehicle is done too (_classify_controller_exit): an exit
                # at the vehicle's end (POWEROFF heard) is not a death mid-run
                ctl.returncode = cproc.returncode
                controller_exit_s = result.sim_time_s
            if vproc.poll() is not None and progress_q.empty():
                break
            if (
                controller_exit_s is not None
                and time.perf_counter() - last_progress_wall > stall_wall_s
                and vproc.poll() is None
            ):
                result.failures.append(
                    f"vehicle stalled at t={result.sim_time_s:.1f} s sim: no progress for "
                    f"{stall_wall_s:g} s wall after the controller exited"
                )
                veh.stopped_by = "runner"
                veh.note = "stalled after the controller exited"
                _stop(vproc, stop_grace_s)
                stalled = True
                break
            if time.perf_counter() - wall_start > timeout:
                result.timed_out = True
                result.failures.append(
                    f"wall-clock timeout: the run took longer than {timeout:g} s (reached "
                    f"t={result.sim_time_s:.1f} of {scenario.duration_s:g} s sim)"
                )
                veh.stopped_by = "timeout"
                _stop(vproc, stop_grace_s)
                break
        reader.join(5.0)
        while not progress_q.empty():  # lines the vehicle printed while it was stopped
            result.sim_time_s, result.vehicle_rtf, _agl = progress_q.get_nowait()
        veh.returncode = vproc.returncode
        if stalled:
            veh.failed = True
        elif result.stopped_by_signal:
            pass  # its exit is the stop's, whatever the code; the run is judged incomplete
        elif veh.returncode != 0 and not result.timed_out:
            veh.failed = True
            veh.note = _describe_exit(veh.returncode)
            _report_failure(result, veh, f"vehicle {veh.note}", paths.vehicle_log)
        elif result.timed_out:
            veh.failed = True
        if cproc.poll() is None and not (result.timed_out or stalled):
            # the vehicle announced its end (HEARTBEAT MAV_STATE_POWEROFF): a controller that
            # heeds it exits by itself once its logs are written; others are stopped below
            with contextlib.suppress(subprocess.TimeoutExpired):
                cproc.wait(controller_exit_grace_s)
        if cproc.poll() is None:
            ctl.stopped_by = "timeout" if result.timed_out else "runner"
            last = _stop(cproc, stop_grace_s)
            ctl.returncode = cproc.returncode
            if last in ("SIGTERM", "SIGKILL"):
                ctl.note = f"did not exit on SIGINT within {stop_grace_s:g} s; needed {last}"
        elif result.stopped_by_signal and controller_exit_s is None:
            ctl.returncode = cproc.returncode  # it ended on the stop (POWEROFF, or the signal)
        else:
            if controller_exit_s is None:
                ctl.returncode = cproc.returncode
                controller_exit_s = result.sim_time_s
            _classify_controller_exit(
                ctl, result, paths, controller_exit_s, link_cut_s, controller_event_exit,
                vehicle_ended=veh.returncode == 0 and not result.timed_out,
                duration_s=scenario.duration_s,
            )  # fmt: skip
        if (
            bar is not None
            and not (result.timed_out or result.stopped_by_signal)
            and veh.returncode == 0
            and result.sim_time_s >= scenario.duration_s - PROGRESS_PERIOD_S - 1e-9
        ):
            bar.finish()
    except KeyboardInterrupt:
        result.failures.append("interrupted (Ctrl-C)")
        for proc, out in ((vproc, veh), (cproc, ctl)):
            if proc is not None:
                _stop(proc, stop_grace_s)
                out.returncode, out.stopped_by = proc.returncode, "runner"
        raise
    finally:
        if bar is not None:
            bar.close()
        for proc in (vproc, cproc):
            if proc is not None and proc.poll() is None:
                _stop(proc, 1.0)
        ctl_log.close()
        veh_log.close()
        result.wall_time_s = time.perf_counter() - wall_start
    return result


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


def _classify_controller_exit(
    ctl: ProcessOutcome,
    result: LaunchResult,
    paths: RunPaths,
    exit_s: float,
    link_cut_s: float,
    event_exit: bool,
    vehicle_ended: bool,
    duration_s: float,
) -> None:
    """What a controller's own exit means, once the vehicle is done too.

    Expected: after a runner event that ends it, or after the vehicle cut the link. An exit at
    the vehicle's end (seen within the last progress period, ``fly`` heeds the POWEROFF
    HEARTBEAT) is never a process failure; a non-zero code there is the controller's own verdict
    on its session, kept in the note. Anything else non-zero, or death by a signal, is a failure.
    """
    code = ctl.returncode
    if event_exit:
        ctl.stopped_by = "event"
        return
    if exit_s >= link_cut_s - 1e-9:
        ctl.stopped_by = "event"
        ctl.note = f"exited after the link outage at {link_cut_s:g} s"
        return
    if code == 0:
        return
    how = _describe_exit(code)
    at_end = vehicle_ended and exit_s >= duration_s - PROGRESS_PERIOD_S - 1e-9
    if at_end and code is not None and code > 0:
        ctl.note = f"{how} at the vehicle's end (its verdict on the session: see its log)"
        return
    ctl.failed = True
    ctl.note = f"{how} at about t={exit_s:.1f} s sim"
    _report_failure(
        result, ctl, f"controller {how} mid-run at about t={exit_s:.1f} s sim", paths.controller_log
    )


def _report_failure(result: LaunchResult, proc: ProcessOutcome, what: str, log: Path) -> None:
    """A process failure in the run's failures, with the process's last line (its own verdict,
    or an exception's) kept in its outcome and quoted, and the log that has the rest."""
    proc.last_line = last_line(log)
    said = f'; its last line: "{proc.last_line}"' if proc.last_line else ""
    result.failures.append(f"{what}{said} (see {log})")


def last_line(path: Path, max_chars: int = 240, tail_bytes: int = 4096) -> str:
    """The last non-empty line of a log file (shortened to ``max_chars``); "" if there is none
    or the file cannot be read."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - tail_bytes))
            tail = f.read().decode("utf-8", "replace")
    except OSError:
        return ""
    lines = [ln.strip() for ln in tail.splitlines() if ln.strip()]
    if not lines:
        return ""
    line = lines[-1]
    return line if len(line) <= max_chars else line[: max_chars - 3] + "..."


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "did not exit"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"was killed by {name}"
    return f"exited with code {code}"


def _fire(ev: Event, phase: str, proc: Process, t_s: float, result: LaunchResult) -> bool:
    """Execute a runner event; returns True if it is expected to end the controller."""
    record = {"index": ev.index, "type": ev.type, "phase": phase, "t_s": ev.t_s if phase ==
              "start" else ev.end_s, "fired_at_s": t_s, "label": ev.label}  # fmt: skip
    ends = False
    try:
        if ev.type == "controller_kill":
            proc.send_signal(SIGNALS[ev.params.get("signal", "KILL")])
            ends = True
        elif ev.type == "controller_stop":
            proc.send_signal(signal.SIGSTOP if phase == "start" else signal.SIGCONT)
    except ProcessLookupError:
        record["note"] = "controller already gone"
    result.fired_events.append(record)
    return ends
