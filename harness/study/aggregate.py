"""Per-run results of a sweep, failure classification (the paper's failure modes), aggregates.

A run is judged by ``sitl run`` (its ``summary.json``); on top of that, a failed run is put in
one of the paper's categories (V.B) from its ``truth.csv``:

- ``crash``: the crash detector fired.
- ``flyaway``: the vehicle climbed away through the controller's safety ceiling and the
  controller landed it (``fly``'s verdict ``SAFETY: height ... above ceiling ...``, which the
  runner keeps in the failure as the controller's last line). The first climb's overshoot, like
  most crashes, but upwards; without the ceiling the paper would have counted it as a crash.
- ``never_airborne``: "the learning process picks up the wrong direction ... making the system
  unresponsive": the vehicle is on the ground for most of the test interval (or never left it).
- ``oscillation``: "the reservoir locks into autonomous oscillations ... which dominate the
  output": airborne, but the altitude error in the test interval is large and periodic (a clear
  autocorrelation peak at a non-zero lag) or simply large.
- ``no_recovery``: airborne and accurate overall, but a recovery criterion failed.
- ``process``: the controller or the vehicle failed (not a learning failure).
- ``incomplete``: the run ended before its scenario's end without a failure of its own (stopped
  by a signal, a vehicle that ended early): not passed, and not a verdict on the controller.
- ``other``: any other failed criterion.

Pure functions on plain data: tests feed synthetic results.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

FAILURE_MODES = (
    "crash", "flyaway", "never_airborne", "oscillation", "no_recovery", "process", "incomplete",
    "other",
)  # fmt: skip

#: summaries before summary_version 2 did not say whether the run reached its end: it did if its
#: sim time is within this of the scenario's duration (a control tick is <= 0.1 s)
LEGACY_END_TOLERANCE_S = 0.1

#: What ``fly``'s safety layer says when the vehicle climbs through its ceiling
#: (``controllers.link.safety``; a real ``fly pid`` under a low ``--ceiling-m`` in
#: tests/test_sitl_run_e2e.py keeps the two in step).
CEILING_VERDICT = "above ceiling"


@dataclass
class SweepRunResult:
    seed: int
    passed: bool
    takeoff_time_s: float | None = None
    test_rmse_m: float | None = None
    failure_mode: str | None = None
    wall_time_s: float | None = None
    sim_time_s: float | None = None
    out_dir: str = ""
    test_window_s: tuple[float, float] | None = None
    failures: list[str] = field(default_factory=list)
    detail: str = ""

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["test_window_s"] = list(self.test_window_s) if self.test_window_s else None
        for k in ("takeoff_time_s", "test_rmse_m", "wall_time_s", "sim_time_s"):
            v = d[k]
            if v is not None and not math.isfinite(v):
                d[k] = None
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> SweepRunResult:
        """The inverse of :meth:`to_json` (keys that are not fields are ignored)."""
        out = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        if out.get("test_window_s") is not None:
            out["test_window_s"] = tuple(out["test_window_s"])
        return cls(**out)


TEST_METRICS = ("rmse_alt_m", "rmse_lateral_m")


def test_metric(summary: dict) -> str | None:
    """The metric that scores the test: the first ``rmse_alt_m`` criterion, else the first
    ``rmse_lateral_m`` one (a lateral scenario)."""
    metrics = {c.get("metric") for c in summary.get("criteria", []) if c.get("window_s")}
    return next((m for m in TEST_METRICS if m in metrics), None)


def test_window(summary: dict) -> tuple[float, float] | None:
    """The test interval: the window of the scoring criterion (:func:`test_metric`)."""
    metric = test_metric(summary)
    for c in summary.get("criteria", []):
        if c.get("metric") == metric and c.get("window_s"):
            return (float(c["window_s"][0]), float(c["window_s"][1]))
    return None


def _criterion_value(summary: dict, metric: str) -> float | None:
    for c in summary.get("criteria", []):
        if c.get("metric") == metric and isinstance(c.get("value"), int | float):
            return float(c["value"])
    m = summary.get("metrics", {}).get(metric, {})
    v = m.get("value") if isinstance(m, dict) else None
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def periodicity(err: np.ndarray, min_lag: int = 18) -> float:
    """Height of the largest autocorrelation peak of ``err`` (mean removed) at lags >=
    ``min_lag`` samples (0.5 s at 36 Hz), in [-1, 1]; 0 for too few samples."""
    e = np.asarray(err, dtype=float)
    e = e - e.mean()
    n = e.size
    if n < 4 * min_lag or not np.any(e):
        return 0.0
    f = np.fft.rfft(e, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[: n // 2]
    ac /= ac[0]
    seg = ac[min_lag:]
    # a peak: the first local maximum after the first zero crossing
    below = np.flatnonzero(seg < 0)
    if below.size == 0:
        return 0.0
    return float(seg[below[0] :].max())


def run_complete(summary: dict) -> bool:
    """Whether the run reached its scenario's end: the summary's own ``complete``, else (older
    summaries) its sim time against the scenario's duration; unknown counts as complete."""
    if "complete" in summary:
        return bool(summary["complete"])
    sim = summary.get("sim_time_s")
    duration = summary.get("scenario", {}).get("duration_s")
    if isinstance(sim, int | float) and isinstance(duration, int | float):
        return sim >= duration - LEGACY_END_TOLERANCE_S
    return True


def run_passed(summary: dict) -> bool:
    """Passed, and over the whole scenario: a run cut short never counts as passed, also in
    summaries written before ``sitl run`` judged completeness."""
    return bool(summary.get("passed")) and run_complete(summary)


def classify(
    summary: dict,
    t_s: np.ndarray | None = None,
    agl_m: np.ndarray | None = None,
    on_ground: np.ndarray | None = None,
    setpoint_m: float | None = None,
    oscillation_rmse_m: float = 0.3,
    periodic_threshold: float = 0.3,
) -> tuple[str | None, str]:
    """Failure mode of a run (``None`` if it passed) and a one-line reason."""
    if run_passed(summary):
        return None, ""
    crashed = summary.get("metrics", {}).get("crashed", {}).get("value")
    if crashed:
        return "crash", "crash detector fired"
    if summary.get("verdict", "incomplete") == "incomplete" and not run_complete(summary):
        # checked before the criteria: they were judged on part of their windows at most
        reason = summary.get("incomplete_reason") or (
            f"sim time {summary.get('sim_time_s')} s of "
            f"{summary.get('scenario', {}).get('duration_s')} s"
        )
        return "incomplete", reason
    failures = summary.get("failures", [])
    proc = [f for f in failures if not f.startswith("criterion failed")]
    crit = [f for f in failures if f.startswith("criterion failed")]
    if any(CEILING_VERDICT in f for f in proc):
        # checked before the test window: the landing that follows leaves it on the ground
        return "flyaway", "climbed through the controller's safety ceiling, which landed it"
    rmse_failed = any("rmse" in f for f in crit)
    window = test_window(summary)
    if t_s is not None and agl_m is not None and window is not None:
        m = (t_s >= window[0]) & (t_s <= window[1])
        if m.any():
            grounded = float(np.mean(on_ground[m])) if on_ground is not None else 0.0
            if grounded > 0.5:
                return "never_airborne", f"on the ground {grounded:.0%} of the test"
            if setpoint_m is not None and test_metric(summary) == "rmse_alt_m":
                err = agl_m[m] - setpoint_m
                rmse = float(np.sqrt(np.mean(err**2)))
                per = periodicity(err)
                if rmse > oscillation_rmse_m and (rmse_failed or not crit):
                    kind = "periodic" if per > periodic_threshold else "aperiodic"
                    return "oscillation", f"test RMSE {rmse:.2f} m, {kind} (acf peak {per:.2f})"
    if any("takeoff" in f or "airborne" in f for f in crit):
        return "never_airborne", "take-off / airborne criterion failed"
    if rmse_failed:
        return "oscillation", "test RMSE criterion failed"
    if any("settling" in f for f in crit):
        return "no_recovery", "a recovery criterion failed"
    if proc and not crit:
        return "process", proc[0]
    return "other", (crit or proc or ["failed"])[0]


def sustained_takeoff(
    t_s: np.ndarray, agl_m: np.ndarray, height_m: float = 0.3, hold_s: float = 5.0
) -> float | None:
    """First time the vehicle is above ``height_m`` and stays there for ``hold_s`` (the issue's
    "first sustained clearance"; a hop during the delay bump does not count)."""
    if t_s is None or agl_m is None or len(t_s) < 2:
        return None
    above = agl_m > height_m
    dt = float(np.median(np.diff(t_s)))
    n = max(1, round(hold_s / dt))
    if len(above) < n:
        return None
    run = np.convolve(above.astype(float), np.ones(n), "valid") >= n
    return float(t_s[int(np.argmax(run))]) if run.any() else None


def result_from_summary(
    summary: dict,
    seed: int,
    out_dir: str = "",
    truth: dict[str, np.ndarray] | None = None,
    setpoint_m: float | None = None,
) -> SweepRunResult:
    window = test_window(summary)
    t = a = g = None
    if truth is not None:
        t, a, g = truth.get("time_s"), truth.get("agl_m"), truth.get("on_ground")
    mode, detail = classify(summary, t, a, g, setpoint_m)
    return SweepRunResult(
        seed=seed,
        passed=run_passed(summary),
        takeoff_time_s=(
            sustained_takeoff(t, a)
            if t is not None and a is not None
            else _criterion_value(summary, "time_to_takeoff_s")
        ),
        test_rmse_m=_criterion_value(summary, test_metric(summary) or "") if window else None,
        failure_mode=mode,
        wall_time_s=summary.get("wall_time_s"),
        sim_time_s=summary.get("sim_time_s"),
        out_dir=out_dir,
        test_window_s=window,
        failures=list(summary.get("failures", [])),
        detail=detail,
    )


def _quartiles(values: list[float]) -> dict[str, float | None]:
    v = [x for x in values if x is not None and math.isfinite(x)]
    if not v:
        return {"median": None, "q1": None, "q3": None, "min": None, "max": None, "n": 0}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {
        "median": float(med), "q1": float(q1), "q3": float(q3),
        "min": float(min(v)), "max": float(max(v)), "n": len(v),
    }  # fmt: skip


def aggregate(
    results: Iterable[SweepRunResult], wall_time_s: float | None = None
) -> dict[str, Any]:
    rs = list(results)
    n = len(rs)
    passed = [r for r in rs if r.passed]
    modes = Counter(r.failure_mode for r in rs if not r.passed)
    return {
        "runs": n,
        "passed": len(passed),
        "success_rate": (len(passed) / n) if n else None,
        "test_rmse_m": _quartiles([r.test_rmse_m for r in rs]),
        "test_rmse_m_passed": _quartiles([r.test_rmse_m for r in passed]),
        "takeoff_time_s": _quartiles([r.takeoff_time_s for r in rs]),
        "failure_modes": {m: modes.get(m, 0) for m in FAILURE_MODES},
        "wall_time_s": wall_time_s,
        "wall_time_per_run_s": _quartiles([r.wall_time_s for r in rs]),
    }


def format_report(agg: dict[str, Any]) -> str:
    def q(d: dict, unit: str) -> str:
        if not d.get("n"):
            return "n/a"
        return f"{d['median']:.3g} {unit} (IQR {d['q1']:.3g}..{d['q3']:.3g})"

    modes = ", ".join(f"{k} {v}" for k, v in agg["failure_modes"].items() if v) or "none"
    rate = agg["success_rate"]
    lines = [
        f"success {agg['passed']}/{agg['runs']}"
        + (f" ({100 * rate:.0f} %)" if rate is not None else ""),
        f"test RMSE {q(agg['test_rmse_m'], 'm')}; take-off {q(agg['takeoff_time_s'], 's')}",
        f"failures: {modes}",
    ]
    if agg.get("wall_time_s") is not None:
        lines.append(
            f"wall time {agg['wall_time_s']:.1f} s; per run {q(agg['wall_time_per_run_s'], 's')}"
        )
    return "\n".join(lines)
