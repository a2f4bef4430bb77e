"""Evaluate a finished run and write ``summary.json``."""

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

from harness.runner.launcher import LaunchResult, RunPaths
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

SUMMARY_VERSION = 1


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
    passed = launch.ok and evaluation.criteria_passed
    sim_time_s = launch.sim_time_s
    if evaluation.data is not None and evaluation.data.truth.get("time_s") is not None:
        t = evaluation.data.truth["time_s"]
        if t.size and t.dtype.kind == "f":
            sim_time_s = float(t[-1])
    wall = launch.wall_time_s
    failures = list(launch.failures)
    if evaluation.problem:
        failures.append(evaluation.problem)
    failures += [
        f"criterion failed: {r.criterion.text} (value {_fmt(r.value)})"
        for r in evaluation.criteria
        if not r.passed
    ]
    return _clean(
        {
            "summary_version": SUMMARY_VERSION,
            "passed": passed,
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
            "criteria": [r.to_json() for r in evaluation.criteria],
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
            "timed_out": launch.timed_out,
            "failures": failures,
            "files": {
                name: p.name if p.parent == paths.out_dir else str(p.relative_to(paths.out_dir))
                for name, p in (
                    ("truth", paths.truth_csv),
                    ("controller_log", paths.controller_csv),
                    ("tlog", paths.tlog),
                    ("vehicle_stdout", paths.vehicle_log),
                    ("controller_stdout", paths.controller_log),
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
