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
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Any

from harness.runner.command_lines import (
    VehicleOptions,
    add_camera_stream,
    controller_argv,
    default_timeout_s,
    free_udp_port,
    udp_port_bound,
    vehicle_argv,
)
from harness.runner.console import RunConsole
from harness.runner.forkserver import ForkedProcess, ForkServer, child_env
from harness.runner.outcome import (
    PROGRESS_PERIOD_S,
    LaunchError,
    LaunchResult,
    ProcessOutcome,
    StopRequest,
    finish_progress,
    judge_controller_exit,
    judge_vehicle_exit,
    last_line,
)
from harness.runner.run_paths import RunPaths
from harness.scenario.schema import Event, Scenario

#: re-exported: the names this module had before the split (callers and tests import them here)
__all__ = [
    "PROGRESS_PERIOD_S", "PROGRESS_RE", "SIGNALS", "LaunchError", "LaunchResult", "Process",
    "ProcessOutcome", "ProgressHook", "RunHandles", "RunPaths", "StopRequest", "VehicleOptions",
    "add_camera_stream", "controller_argv", "default_timeout_s", "free_udp_port", "last_line",
    "launch", "udp_port_bound", "vehicle_argv",
]  # fmt: skip

#: a run's process: exec'd (``sitl run``) or forked by a :class:`ForkServer` (``sitl sweep``)
Process = subprocess.Popen | ForkedProcess

PROGRESS_RE = re.compile(
    r"^progress t_s=([-+0-9.eE]+) rtf=([-+0-9.eEinfa]+)(?: agl_m=([-+0-9.eEinfa]+))?\s*$"
)
SIGNALS = {"KILL": signal.SIGKILL, "TERM": signal.SIGTERM, "INT": signal.SIGINT}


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
        else:
            judge_vehicle_exit(result, veh, paths)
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
            judge_controller_exit(result, paths, scenario, controller_exit_s, controller_event_exit)
        finish_progress(bar, result, scenario.duration_s)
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
