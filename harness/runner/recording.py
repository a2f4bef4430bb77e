"""Evaluate a finished run and write ``summary.json``.

A run is judged ``pass``, ``fail`` or ``incomplete``. Incomplete: its truth.csv stops short of
the scenario's end (stopped by a signal, or a vehicle that ended early without failing), so the
criteria whose windows it never reached cannot be judged; it never passes. A short run with a
process failure (vehicle killed, wall-clock timeout, stall) or a criterion that failed on a window
it did cover stays a ``fail``.
"""

from __future__ import annotations

import json
import math
import platform
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from harness.runner.launcher import PROGRESS_PERIOD_S, LaunchResult, RunPaths
from harness.scenario.criteria import CriterionResult
from harness.scenario.metrics import (
    DEFAULT_REPORT,
    METRICS,
    MetricValue,
    RunData,
    evaluate_metric,
    read_csv_columns,
)
from harness.scenario.schema import Scenario

#: 2: ``verdict`` (pass / fail / incomplete), ``complete``, ``incomplete_reason``; a criterion's
#: verdict may be ``incomplete`` (its window reaches past the end of an incomplete run)
SUMMARY_VERSION = 2

#: a run is complete when its truth.csv reaches the scenario's end within this many control ticks
END_TOLERANCE_TICKS = 1.5


@dataclass(frozen=True)
class Completeness:
    """How far the run got: ``reached_s`` of simulation time, and why it is short if it is."""

    reached_s: float
    tolerance_s: float
    reason: str | None = None

    @property
    def complete(self) -> bool:
        return self.reason is None


def completeness(scenario: Scenario, launch: LaunchResult, evaluation: Evaluation) -> Completeness:
    """Judged by the sim time truth.csv reached against the scenario's duration (the vehicle's
    last progress line when there is no truth.csv), not by how the processes exited: a vehicle
    that ends early with exit code 0 has still not flown the scenario."""
    reached, tol = launch.sim_time_s, PROGRESS_PERIOD_S + 1e-9
    t = evaluation.data.truth.get("time_s") if evaluation.data is not None else None
    if t is not None and t.size and t.dtype.kind == "f":
        reached, tol = float(t[-1]), END_TOLERANCE_TICKS / scenario.vehicle.control_hz
    if reached >= scenario.duration_s - tol:
        return Completeness(reached, tol)  # a stop after the end cut nothing off
    at = f"sim t = {reached:.1f} s of {scenario.duration_s:g} s"
    if launch.stopped_by_signal:
        return Completeness(reached, tol, f"stopped by {launch.stopped_by_signal} at {at}")
    veh = launch.vehicle
    if veh.pid is None:
        return Completeness(reached, tol, f"the vehicle did not start ({at})")
    if veh.stopped_by == "timeout":
        return Completeness(reached, tol, f"the wall-clock timeout stopped the vehicle at {at}")
    if veh.stopped_by is not None:
        return Completeness(reached, tol, f"the runner stopped the vehicle at {at} ({veh.note})")
    return Completeness(reached, tol, f"the vehicle ended at {at} (exit code {veh.returncode})")


def versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("smp-sitl", "jsbsim", "pymavlink", "numpy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out


@dataclass
class Evaluation:
    data: RunData | None
    metrics: dict[str, MetricValue]
    criteria: list[CriterionResult]
    problem: str | None = None  # why the logs could not be evaluated

    @property
    def criteria_passed(self) -> bool:
        return self.problem is None and all(r.passed for r in self.criteria)


def _read_optional_csv(path: Path) -> dict[str, np.ndarray] | None:
    """A log the metrics can do without: ``None`` if it is missing or unreadable."""
    if not path.is_file():
        return None
    try:
        return read_csv_columns(path)
    except (OSError, UnicodeDecodeError):
        return None


def load_run_data(scenario: Scenario, paths: RunPaths) -> RunData:
    return RunData(
        read_csv_columns(paths.truth_csv),
        scenario.metric_setpoints,
        scenario.duration_s,
        _read_optional_csv(paths.controller_csv),
        alt_reference=scenario.alt_reference,
        vehicle_latency=_read_optional_csv(paths.step_latency_csv),
    )


def evaluate(scenario: Scenario, paths: RunPaths) -> Evaluation:
    """Metrics over the whole run plus every criterion, from the files in ``paths``."""
    problem = None
    data = None
    try:
        data = load_run_data(scenario, paths)
        if "time_s" not in data.truth or data.truth["time_s"].size == 0:
            problem = f"{paths.truth_csv.name} has no rows"
    except OSError as exc:
        problem = f"cannot read {paths.truth_csv.name}: {exc.strerror or exc}"
    if problem is not None or data is None:
        nan = MetricValue(math.nan, problem)
        results = [CriterionResult(c, nan, False, problem) for c in scenario.criteria]
        return Evaluation(None, {}, results, problem)
    whole = (0.0, scenario.duration_s)
    metrics = {name: evaluate_metric(name, data, whole) for name in DEFAULT_REPORT}
    results = [c.evaluate(data) for c in scenario.criteria]
    return Evaluation(data, metrics, results)


def _clean(value: Any) -> Any:
    """JSON-safe: nan/inf -> None, recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def build_summary(
    scenario: Scenario,
    seed: int,
    paths: RunPaths,
    launch: LaunchResult,
    evaluation: Evaluation,
    plots: list[Path],
    started_utc: datetime,
) -> dict[str, Any]:
    done = completeness(scenario, launch, evaluation)
    sim_time_s = done.reached_s
    criteria = [r.to_json() for r in evaluation.criteria]
    judged = list(evaluation.criteria)
    if not done.complete:
        # a window the run never reached cannot pass (nor fail) on the part it did reach
        judged = []
        for r, c in zip(evaluation.criteria, criteria, strict=True):
            if r.criterion.window[1] > done.reached_s + done.tolerance_s:
                c["verdict"] = "incomplete"
                c["reason"] = (
                    f"not judged: its window ends at {r.criterion.window[1]:g} s, the run at "
                    f"{done.reached_s:.1f} s; the value is over the part it reached"
                )
            else:
                judged.append(r)
    if done.complete:
        verdict = "pass" if launch.ok and evaluation.criteria_passed else "fail"
    else:  # what failed before the end stays failed; only an open verdict is "incomplete"
        verdict = "incomplete" if launch.ok and all(r.passed for r in judged) else "fail"
    wall = launch.wall_time_s
    failures = list(launch.failures)  # the cause first, if a process failed
    if done.reason:
        failures.append(f"incomplete: {done.reason}")
    if evaluation.problem:
        failures.append(evaluation.problem)
    failures += [
        f"criterion failed: {r.criterion.text} (value {_fmt(r.value)})"
        for r in judged
        if not r.passed
    ]
    return _clean(
        {
            "summary_version": SUMMARY_VERSION,
            "passed": verdict == "pass",
            "verdict": verdict,
            "complete": done.complete,
            "incomplete_reason": done.reason,
            "scenario": {
                "name": scenario.name,
                "description": scenario.description,
                "path": str(scenario.path) if scenario.path else None,
                "sha256": scenario.sha256,
                "duration_s": scenario.duration_s,
                "clock": scenario.vehicle.clock,
            },
            "seed": seed,
            "started_utc": started_utc.isoformat(timespec="seconds"),
            "versions": versions(),
            "wall_time_s": wall,
            "sim_time_s": sim_time_s,
            "realtime_factor": sim_time_s / wall if wall > 0 else None,
            "vehicle_reported_rtf": launch.vehicle_rtf,
            "metrics": {
                name: {
                    "value": mv.to_json(),
                    "unit": METRICS[name].unit,
                    "window_s": [0.0, scenario.duration_s],
                    **({"reason": mv.reason} if mv.reason else {}),
                }
                for name, mv in evaluation.metrics.items()
            },
            "criteria": criteria,
            "events": [e.to_json() for e in scenario.events],
            "fired_events": launch.fired_events,
            "processes": {
                "controller": launch.controller.to_json(),
                "vehicle": launch.vehicle.to_json(),
            },
            "exit_codes": {
                "controller": launch.controller.returncode,
                "vehicle": launch.vehicle.returncode,
            },
            "mavlink_port": launch.port,
            "execution": launch.execution,
            "timed_out": launch.timed_out,
            "stopped_by_signal": launch.stopped_by_signal,
            "failures": failures,
            "files": {
                name: p.name if p.parent == paths.out_dir else str(p.relative_to(paths.out_dir))
                for name, p in (
                    ("truth", paths.truth_csv),
                    ("controller_log", paths.controller_csv),
                    ("tlog", paths.tlog),
                    ("vehicle_stdout", paths.vehicle_log),
                    ("controller_stdout", paths.controller_log),
                    ("mcap", paths.mcap),
                    ("replay", paths.replay_html),
                    *((f"plot_{p.stem}", p) for p in plots),
                )
                if p.exists()
            },
        }
    )


def format_value(value: float | bool | None) -> str:
    """A metric value as the reports show it (``None``: not computed)."""
    if isinstance(value, bool):
        return str(value).lower()
    return "n/a" if value is None else f"{value:.4g}"


def _fmt(value: MetricValue) -> str:
    v = value.value
    if not isinstance(v, bool) and math.isnan(v):
        return f"n/a: {value.reason}" if value.reason else "n/a"
    return format_value(v)


def write_summary(paths: RunPaths, summary: dict[str, Any]) -> None:
    tmp = paths.summary_json.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    tmp.replace(paths.summary_json)


def now_utc() -> datetime:
    return datetime.now(UTC)
