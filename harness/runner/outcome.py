"""What a run's two ends did: each one's outcome (:class:`ProcessOutcome`), the run's
(:class:`LaunchResult`), a caller's request to stop early (:class:`StopRequest`), and what an
end means once the run is over (a controller's exit mid-run, at the vehicle's end, after a link
cut). Shared by the two-process launcher and the in-process one, so that both judge alike.
"""

from __future__ import annotations

import os
import signal
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from harness.runner.run_paths import RunPaths

if TYPE_CHECKING:
    from harness.scenario.schema import Scenario

#: the vehicle prints a progress line every this many seconds of simulation time
PROGRESS_PERIOD_S = 1.0


@dataclass
class ProcessOutcome:
    name: str
    argv: list[str]
    pid: int | None = None
    returncode: int | None = None
    #: None (exited by itself), "runner", "event", "timeout", "failsafe" (after the vehicle's)
    stopped_by: str | None = None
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
    port: int | None
    """The UDP port the two processes met on (``None`` in-process: the link is in memory)."""
    wall_time_s: float = 0.0
    sim_time_s: float = 0.0
    vehicle_rtf: float | None = None
    timed_out: bool = False
    stopped_by_signal: str | None = None
    """The signal (``"SIGTERM"``) on which the runner ended the run before its end, if any."""
    fired_events: list[dict[str, Any]] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    execution: str = "two-process"
    """``"two-process"`` (:func:`harness.runner.launcher.launch`) or ``"in-process"``
    (:func:`harness.runner.inprocess_launch.launch_in_process`)."""

    @property
    def ok(self) -> bool:
        return not self.failures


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

    Expected: after a runner event that ends it, after the vehicle cut the link, or after the
    vehicle's failsafe took over (truth.csv's first ``failsafe`` mark). An exit at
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
    failsafe_s = first_failsafe_s(paths.truth_csv)
    if exit_s >= failsafe_s - 1e-9:
        # the vehicle's failsafe (battery, position or link loss ...) took the control away:
        # a controller that ends its session then does what it should
        ctl.stopped_by = "failsafe"
        ctl.note = f"exited after the vehicle's failsafe at {failsafe_s:g} s"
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


def link_cut_s(scenario: Scenario) -> float:
    """Sim time the vehicle first cuts the link to the controller (a ``link_outage`` event not
    only toward the vehicle; inf: none): a controller that gives up after it does what it should."""
    return min(
        (e.t_s for e in scenario.events
         if e.type == "link_outage" and e.params.get("direction") != "to_vehicle"),
        default=float("inf"),
    )  # fmt: skip


def judge_vehicle_exit(result: LaunchResult, veh: ProcessOutcome, paths: RunPaths) -> None:
    """What the vehicle's exit code means once it has ended (both launchers judge alike): a
    stop's end is the stop's, a non-zero code is a failure, a timeout fails it quietly."""
    if result.stopped_by_signal:
        return  # its end is the stop's, whatever the code; the run is judged incomplete
    if veh.returncode != 0 and not result.timed_out:
        veh.failed = True
        veh.note = _describe_exit(veh.returncode)
        _report_failure(result, veh, f"vehicle {veh.note}", paths.vehicle_log)
    elif result.timed_out:
        veh.failed = True


def judge_controller_exit(
    result: LaunchResult, paths: RunPaths, scenario: Scenario, exit_s: float, event_exit: bool
) -> None:
    """The controller's own exit judged against the scenario (its link cuts, its duration) and
    the vehicle's end, the same way in both launchers."""
    _classify_controller_exit(
        result.controller, result, paths, exit_s, link_cut_s(scenario), event_exit,
        vehicle_ended=result.vehicle.returncode == 0 and not result.timed_out,
        duration_s=scenario.duration_s,
    )  # fmt: skip


def finish_progress(bar: Any, result: LaunchResult, duration_s: float) -> None:
    """Fill the progress bar only for a run that reached its end: not stopped, not timed out,
    the vehicle exited 0 within the last progress period of the scenario's duration."""
    if (
        bar is not None
        and not (result.timed_out or result.stopped_by_signal)
        and result.vehicle.returncode == 0
        and result.sim_time_s >= duration_s - PROGRESS_PERIOD_S - 1e-9
    ):
        bar.finish()


def first_failsafe_s(truth_csv: Path) -> float:
    """Sim time of truth.csv's first ``failsafe`` event mark (inf: none, or no file)."""
    try:
        with truth_csv.open(encoding="utf-8") as f:
            next(f, None)  # header
            for line in f:
                if "failsafe" in line:
                    t, _, rest = line.partition(",")
                    if "failsafe" in rest.rsplit(",", 1)[-1].strip().split("|"):
                        return float(t)
    except (OSError, ValueError):
        pass
    return float("inf")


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
