"""``sitl run --in-process``: run a scenario with :class:`~harness.runner.inprocess.InProcessRun`
and report it as :func:`harness.runner.launcher.launch` reports a two-process run.

The result is the same :class:`~harness.runner.outcome.LaunchResult` (``execution`` says which
way it ran): both ends get a :class:`~harness.runner.outcome.ProcessOutcome` with the command
line that the two-process run would exec (it is the one parsed here), the exit status
``fly``'s and ``sitl vehicle``'s main would have returned, and the same judgement of how each
ended (:func:`~harness.runner.outcome._classify_controller_exit`). Progress lines drive the
console bar, the progress hook, a :class:`~harness.runner.outcome.StopRequest` and the
wall-clock timeout, as they do in the launcher.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from typing import Any

from harness.runner.command_lines import VehicleOptions, default_timeout_s
from harness.runner.console import RunConsole
from harness.runner.inprocess import InProcessRun
from harness.runner.launcher import PROGRESS_RE, ProgressHook, RunHandles
from harness.runner.outcome import (
    LaunchResult,
    ProcessOutcome,
    StopRequest,
    _report_failure,
    finish_progress,
    judge_controller_exit,
    judge_vehicle_exit,
)
from harness.runner.run_paths import RunPaths
from harness.scenario.schema import Scenario


class InProcessPeer:
    """What a progress hook gets for each end (``RunHandles``): this process's pid and the
    end's exit status once it has one. There is no process to signal: ``send_signal`` raises."""

    def __init__(self, code) -> None:
        self.pid = os.getpid()
        self._code = code

    @property
    def returncode(self) -> int | None:
        return self._code()

    def poll(self) -> int | None:
        return self._code()

    def send_signal(self, sig: int) -> None:
        raise ProcessLookupError("an in-process run has no process per end to signal")


def launch_in_process(
    scenario: Scenario,
    paths: RunPaths,
    *,
    seed: int,
    timeout_wall_s: float | None = None,
    progress: bool = True,
    on_progress: ProgressHook | None = None,
    python: str = sys.executable,
    vehicle_options: VehicleOptions | None = None,
    controller_exit_grace_s: float = 2.0,
    stop: StopRequest | None = None,
    **_two_process_only: Any,
) -> LaunchResult:
    """Run the scenario in this process to completion; never raises for an end's failure (see
    ``failures``). Options of the two-process launcher that concern processes (a fork server,
    a stand-in vehicle, stop grace) are accepted and do not apply."""
    stop = stop or StopRequest()
    timeout = default_timeout_s(scenario) if timeout_wall_s is None else timeout_wall_s
    ctl = ProcessOutcome("controller", [], pid=os.getpid())
    veh = ProcessOutcome("vehicle", [], pid=None)
    result = LaunchResult(ctl, veh, None, execution="in-process")
    bar = RunConsole(scenario.name, scenario.duration_s, paths.controller_log) if progress else None
    wall_start = time.perf_counter()
    run: InProcessRun | None = None

    def on_line(text: str) -> None:
        m = PROGRESS_RE.match(text)
        if m is None or run is None:
            return
        t_s, rtf = float(m.group(1)), float(m.group(2))
        agl_m = None if m.group(3) is None else float(m.group(3))
        result.sim_time_s, result.vehicle_rtf = t_s, rtf
        if bar is not None:
            bar.update(t_s, rtf, agl_m)
        if on_progress is not None:
            on_progress(t_s, handles)
        vehicle = run.vehicle
        if vehicle is None or veh.stopped_by is not None:
            return
        if stop.requested:
            result.stopped_by_signal = stop.signal_name
            veh.stopped_by = "runner"
            veh.note = f"stopped at about t={t_s:.1f} s sim on {stop.signal_name}"
            said = (
                f"sitl run: {stop.signal_name}: stopping the run at about t={t_s:.1f} s sim, "
                "keeping its data (send it again to abort at once)"
            )
            (bar.write if bar is not None else print)(said, file=sys.stderr)
            vehicle.stop()
        elif time.perf_counter() - wall_start > timeout:
            result.timed_out = True
            result.failures.append(
                f"wall-clock timeout: the run took longer than {timeout:g} s (reached "
                f"t={t_s:.1f} of {scenario.duration_s:g} s sim)"
            )
            veh.stopped_by = "timeout"
            vehicle.stop()

    run = InProcessRun(
        scenario, paths, seed=seed, vehicle_options=vehicle_options, pause_each_tick=False,
        on_progress_line=on_line, python=python,
    )  # fmt: skip
    handles = RunHandles(
        InProcessPeer(lambda: run.controller_code), InProcessPeer(lambda: run.vehicle_code), paths
    )
    try:
        run.reset()  # the controller first, then the vehicle: to its end (no pauses)
        ctl.argv, veh.argv = run.controller_argv, run.vehicle_argv
        if run.done and run.vehicle is None and run.vehicle_code is None:
            ctl.returncode, ctl.failed = run.controller_code, True
            ctl.note = "exited before the run started"
            _report_failure(
                result, ctl, f"controller exited with code {ctl.returncode} before the vehicle "
                "started", paths.controller_log,
            )  # fmt: skip
            return result
        run.finish_controller(grace_wall_s=controller_exit_grace_s)
        veh.pid = os.getpid()
        _judge(result, run, scenario, paths, bar)
    except KeyboardInterrupt:
        result.failures.append("interrupted (Ctrl-C)")
        ctl.stopped_by = veh.stopped_by = "runner"
        raise
    finally:
        if bar is not None:
            bar.close()
        with contextlib.suppress(Exception):
            run.close()
        result.wall_time_s = time.perf_counter() - wall_start
    return result


def _judge(
    result: LaunchResult, run: InProcessRun, scenario: Scenario, paths: RunPaths, bar
) -> None:
    """Each end's outcome once both have ended, as the launcher judges processes."""
    ctl, veh = result.controller, result.vehicle
    veh.returncode = run.vehicle_code
    ctl.returncode = run.controller_code
    if run.controller_died_unanswered:
        veh.stopped_by, veh.failed = "runner", True
        veh.note = "stopped: the controller exited before it answered"
        result.failures.append(
            f"vehicle stopped at t={run.sim_time_s:.1f} s sim: the controller exited (code "
            f"{ctl.returncode}) before it answered the vehicle (see {paths.controller_log})"
        )
    else:
        judge_vehicle_exit(result, veh, paths)
    if run.controller_interrupted:
        ctl.stopped_by = "timeout" if result.timed_out else "runner"
        ctl.note = "did not end after the vehicle's end; interrupted"
    elif not result.stopped_by_signal and not run.controller_died_unanswered:
        exit_s = run.controller_exit_s if run.controller_exit_s is not None else result.sim_time_s
        judge_controller_exit(result, paths, scenario, exit_s, False)
    finish_progress(bar, result, scenario.duration_s)
