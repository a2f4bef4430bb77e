"""Metrics over a recorded run, evaluated on a time window.

Two layers:

- small pure functions over numpy arrays (``rmse``, ``tilt_deg``, ``settling_time`` ...), easy to
  test with synthetic data;
- :data:`METRICS`, the registry that criteria and ``summary.json`` use: each :class:`MetricSpec`
  knows its unit, whether it is a number or a boolean, which parameters it takes and how to
  compute itself from a :class:`RunData` (truth columns, setpoint schedule, controller log) over a
  window ``(t0_s, t1_s)`` (simulation seconds; t0 <= t < t1, or t <= t1 when t1 is the run's end).

A metric that cannot be computed (no samples in the window, a column missing from the log, a
vehicle that never took off) returns ``nan``; a criterion over ``nan`` fails with that reason.

The data types live in :mod:`harness.scenario.run_data` and the CSV reader in
:mod:`harness.scenario.csv_columns`; every name this module had before the split is still
importable from here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from harness.scenario.csv_columns import (
    CsvColumns,
    _column_array,
    _split_rows,
    _split_table,
    read_csv_columns,
)
from harness.scenario.recovery import recovery_time
from harness.scenario.run_data import MissingData, RunData, SetpointSchedule

#: re-exported: every name this module had before the split (the runner and tests import them)
__all__ = [
    "CsvColumns", "MissingData", "RunData", "SetpointSchedule", "_column_array", "_split_rows",
    "_split_table", "read_csv_columns",
]  # fmt: skip

# --------------------------------------------------------------------------------------------
# Pure array functions


def window_mask(
    t_s: np.ndarray, window: tuple[float, float], eps: float = 1e-6, include_end: bool = True
) -> np.ndarray:
    """Samples with ``t0 <= t <= t1`` (``t0 <= t < t1`` with ``include_end=False``), with a
    little slack for float time stamps (the tick at 20 s is stamped 19.99999999...)."""
    t0, t1 = window
    if include_end:
        return (t_s >= t0 - eps) & (t_s <= t1 + eps)
    return (t_s >= t0 - eps) & (t_s < t1 - eps)


def rmse(err: np.ndarray) -> float:
    err = np.asarray(err, dtype=float)
    return float(np.sqrt(np.mean(err * err))) if err.size else math.nan


def max_abs(err: np.ndarray) -> float:
    err = np.asarray(err, dtype=float)
    return float(np.max(np.abs(err))) if err.size else math.nan


def tilt_deg(roll_rad: np.ndarray, pitch_rad: np.ndarray) -> np.ndarray:
    """Angle between body down axis and NED down [deg] for ZYX Euler angles."""
    c = np.clip(np.cos(roll_rad) * np.cos(pitch_rad), -1.0, 1.0)
    return np.degrees(np.arccos(c))


def first_time(t_s: np.ndarray, condition: np.ndarray) -> float:
    """Time of the first sample where ``condition`` holds, ``nan`` if never."""
    idx = np.flatnonzero(condition)
    return float(t_s[idx[0]]) if idx.size else math.nan


def settling_time(t_s: np.ndarray, err: np.ndarray, band: float) -> float:
    """Time from ``t_s[0]`` until ``|err|`` enters the band and stays in it to the last sample.

    ``nan`` if the last sample is outside the band (never settles) or there are no samples.
    """
    if t_s.size == 0:
        return math.nan
    outside = np.abs(err) > band
    if outside[-1]:
        return math.nan
    idx = np.flatnonzero(outside)
    if idx.size == 0:
        return 0.0
    return float(t_s[idx[-1] + 1] - t_s[0])


def overshoot(err: np.ndarray) -> float:
    """Largest excursion past the setpoint, for ``err = measured - setpoint`` over a window.

    The approach direction is the sign of the error at the window start (a vehicle below its
    setpoint overshoots upwards); with zero initial error, the largest absolute error.
    """
    err = np.asarray(err, dtype=float)
    if err.size == 0:
        return math.nan
    direction = -np.sign(err[0])
    if direction == 0:
        return max_abs(err)
    return float(max(0.0, np.max(direction * err)))


# --------------------------------------------------------------------------------------------
# Registry


@dataclass(frozen=True)
class MetricParam:
    """A metric parameter: ``kind`` is ``"float"`` (a number), ``"time"`` (a time expression like
    ``events[0].end + 2``, resolved to seconds when the scenario loads) or ``"choice"``."""

    kind: str
    default: Any
    choices: tuple[str, ...] = ()
    min: float | None = None


@dataclass(frozen=True)
class MetricSpec:
    name: str
    kind: str  # "float" | "bool"
    unit: str
    description: str
    compute: Callable[..., float | bool]
    params: Mapping[str, MetricParam] = field(default_factory=dict)


AXES = ("alt", "north", "east", "lateral")
PX4_FAILSAFE_MODES = ("LAND", "HOLD", "LOITER", "RTL", "DESCEND", "TERMINATION")
PX4_FAILSAFE_CUSTOM = {
    # (main, sub) of PX4's custom_mode = main << 16 | sub << 24
    (4, 3): "AUTO_LOITER",
    (4, 5): "AUTO_RTL",
    (4, 6): "AUTO_LAND",
    (4, 10): "AUTO_PRECLAND",
}


def _windowed(data: RunData, window: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    t = data.t_s
    # a window ends *before* the tick at its end time (that tick belongs to what follows, e.g.
    # the setpoint after an event), except a window that ends with the run
    m = window_mask(t, window, include_end=window[1] >= data.duration_s - 1e-6)
    return t, m


def _axis_error(data: RunData, axis: str) -> np.ndarray:
    t = data.t_s
    sp_alt, sp_n, sp_e = data.setpoints.at(t)
    if axis == "alt":
        return data.alt_m() - sp_alt
    if axis == "north":
        return data.numeric("north_m") - sp_n
    if axis == "east":
        return data.numeric("east_m") - sp_e
    if axis == "lateral":
        return np.hypot(data.numeric("north_m") - sp_n, data.numeric("east_m") - sp_e)
    raise MissingData(f"unknown axis {axis}")


def _rmse_axis(axis: str) -> Callable[..., float]:
    def compute(data: RunData, window: tuple[float, float]) -> float:
        _, m = _windowed(data, window)
        return rmse(_axis_error(data, axis)[m])

    return compute


def _max_axis(axis: str) -> Callable[..., float]:
    def compute(data: RunData, window: tuple[float, float]) -> float:
        _, m = _windowed(data, window)
        return max_abs(_axis_error(data, axis)[m])

    return compute


def _time_to_takeoff(data: RunData, window: tuple[float, float], height_m: float) -> float:
    t, m = _windowed(data, window)
    cond = data.airborne() & (data.alt_m() >= height_m) & m
    return first_time(t, cond) - window[0]


def _airborne_fraction(data: RunData, window: tuple[float, float]) -> float:
    _, m = _windowed(data, window)
    air = data.airborne()[m]
    return float(np.mean(air)) if air.size else math.nan


def _time_airborne(data: RunData, window: tuple[float, float]) -> float:
    t, m = _windowed(data, window)
    if np.count_nonzero(m) < 2:
        return math.nan
    air = data.airborne()
    dt = np.diff(t, append=t[-1])
    return float(np.sum(dt[m & air]))


def _max_tilt(data: RunData, window: tuple[float, float]) -> float:
    _, m = _windowed(data, window)
    tilt = tilt_deg(data.numeric("roll_rad"), data.numeric("pitch_rad"))
    return max_abs(tilt[m])


def _crashed(data: RunData, window: tuple[float, float]) -> bool:
    _, m = _windowed(data, window)
    col = data.numeric("crashed")
    return bool(np.any(col[m] > 0.5))


def _landed(data: RunData, window: tuple[float, float]) -> bool:
    """On the ground and not armed at the last sample of the window (a completed landing)."""
    _, m = _windowed(data, window)
    if not np.any(m):
        raise MissingData("no samples in the window")
    last = np.flatnonzero(m)[-1]
    on_ground = data.numeric("on_ground")[last] > 0.5
    armed = data.numeric("armed")[last] > 0.5 if "armed" in data.truth else False
    return bool(on_ground and not armed)


def _max_abs_rate(data: RunData, window: tuple[float, float], axis: str) -> float:
    _, m = _windowed(data, window)
    col = {"vertical": "vd_mps", "north": "vn_mps", "east": "ve_mps"}[axis]
    return max_abs(data.numeric(col)[m])


def mode_names(mode: np.ndarray) -> np.ndarray:
    """Mode column as upper-case names (PX4 custom_mode integers decoded where known)."""
    if mode.dtype.kind in "fiub":
        out = []
        for v in mode:
            if not np.isfinite(v):
                out.append("")
                continue
            cm = int(v)
            main, sub = (cm >> 16) & 0xFF, (cm >> 24) & 0xFF
            if main == 6:
                out.append("OFFBOARD")
            else:
                out.append(PX4_FAILSAFE_CUSTOM.get((main, sub), f"MODE_{cm}"))
        return np.array(out, dtype=str)
    return np.char.upper(mode.astype(str))


def _failsafe_triggered(data: RunData, window: tuple[float, float]) -> bool:
    _, m = _windowed(data, window)
    if "failsafe" in data.truth and data.truth["failsafe"].dtype.kind in "fiub":
        return bool(np.any(data.truth["failsafe"][m] > 0.5))
    ev = data.truth.get("event")
    if (
        ev is not None
        and ev.dtype.kind == "U"
        and np.any(np.char.find(np.char.lower(ev[m]), "failsafe") >= 0)
    ):
        return True
    names = mode_names(data.column("mode"))
    was_offboard = np.maximum.accumulate(np.char.find(names, "OFFBOARD") >= 0)
    is_fs = np.zeros(names.shape, dtype=bool)
    for key in PX4_FAILSAFE_MODES:
        is_fs |= np.char.find(names, key) >= 0
    return bool(np.any(is_fs & was_offboard & m))


def _distance_to(data: RunData, north_m: float, east_m: float, alt_m: float) -> np.ndarray:
    """3-D distance of every sample to a point (north/east as truth's, alt as the scenario's
    alt_reference), or the horizontal one when ``alt_m`` is NaN."""
    d_n = data.numeric("north_m") - north_m
    d_e = data.numeric("east_m") - east_m
    if math.isnan(alt_m):
        return np.hypot(d_n, d_e)
    return np.sqrt(d_n * d_n + d_e * d_e + (data.alt_m() - alt_m) ** 2)


def _position_error(
    data: RunData, window: tuple[float, float], north_m: float, east_m: float, alt_m: float,
    stat: str,
) -> float:  # fmt: skip
    _, m = _windowed(data, window)
    d = _distance_to(data, north_m, east_m, alt_m)[m]
    if d.size == 0:
        return math.nan
    if stat == "final":
        return float(d[-1])
    return rmse(d) if stat == "rmse" else float(np.max(d))


def _arrived(
    data: RunData, window: tuple[float, float], north_m: float, east_m: float, alt_m: float,
    within_m: float,
) -> bool:  # fmt: skip
    _, m = _windowed(data, window)
    if not np.any(m):
        raise MissingData("no samples in the window")
    return bool(np.any(_distance_to(data, north_m, east_m, alt_m)[m] <= within_m))


MODE_CHOICES = ("OFFBOARD", "HOLD", "LAND", "TAKEOFF", "RTL", "ORBIT", "GUIDED", "POSCTL",
                "ALTCTL", "MANUAL", "STABILIZED", "ACRO")  # fmt: skip


def _mode_seen(data: RunData, window: tuple[float, float], name: str) -> bool:
    _, m = _windowed(data, window)
    return bool(np.any(mode_names(data.column("mode"))[m] == name))


LATENCY_COLUMNS = ("step_latency_ms", "latency_ms", "step_time_ms", "compute_ms")
LATENCY_US_COLUMNS = ("step_latency_us", "step_time_us", "compute_us")


def _controller_latency(data: RunData, window: tuple[float, float], stat: str) -> float:
    log = data.controller
    has_own = log is not None and any(
        n in log and log[n].dtype.kind == "f" for n in (*LATENCY_COLUMNS, *LATENCY_US_COLUMNS)
    )
    if not has_own and data.vehicle_latency:
        log = data.vehicle_latency
    if not log:
        raise MissingData("no controller log")
    col = None
    for name in LATENCY_COLUMNS:
        if name in log and log[name].dtype.kind == "f":
            col = log[name]
    for name in LATENCY_US_COLUMNS:
        if col is None and name in log and log[name].dtype.kind == "f":
            col = log[name] / 1000.0
    if col is None:
        raise MissingData("controller log has no step latency column")
    t = next((log[n] for n in ("time_s", "t_s", "vehicle_time_s") if n in log), None)
    vals = col[window_mask(t, window)] if t is not None and t.dtype.kind == "f" else col
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return math.nan
    if stat == "max":
        return float(np.max(vals))
    if stat == "p95":
        return float(np.percentile(vals, 95))
    return float(np.mean(vals))


def _settling(data: RunData, window: tuple[float, float], band_m: float, axis: str) -> float:
    t, m = _windowed(data, window)
    return settling_time(t[m], _axis_error(data, axis)[m], band_m)


def _baseline_rmse(data: RunData, start_s: float, end_s: float, axis: str) -> float:
    _, m = _windowed(data, (start_s, end_s))
    base = rmse(_axis_error(data, axis)[m])
    if not base > 0.0:
        raise MissingData(f"no baseline RMSE over [{start_s:g}, {end_s:g}] s")
    return base


def _rmse_ratio(data: RunData, window: tuple[float, float], baseline_start: float,
                baseline_end: float, axis: str) -> float:  # fmt: skip
    base = _baseline_rmse(data, baseline_start, baseline_end, axis)
    return _rmse_axis(axis)(data, window) / base


def _rmse_recovery(
    data: RunData, window: tuple[float, float], baseline_start: float, baseline_end: float,
    ratio: float, span_s: float, axis: str,
) -> float:  # fmt: skip
    limit = ratio * _baseline_rmse(data, baseline_start, baseline_end, axis)
    t, m = _windowed(data, window)
    return recovery_time(t[m], _axis_error(data, axis)[m], span_s, limit)


def _delay_settling(
    data: RunData, window: tuple[float, float], low_steps: float, high_steps: float
) -> float:
    """From the window start until the controller's ``delay_steps`` (fly smp's T) is within
    [low_steps, high_steps] and stays there to the window end."""
    log = data.controller
    if not log or "delay_steps" not in log or log["delay_steps"].dtype.kind != "f":
        raise MissingData("controller log has no delay_steps column (fly smp)")
    t = next((log[n] for n in ("t_s", "time_s") if n in log), None)
    if t is None or t.dtype.kind != "f":
        raise MissingData("controller log has no time column")
    m = window_mask(t, window)
    value = log["delay_steps"][m]
    outside = ~((value >= low_steps) & (value <= high_steps))  # NaN (no estimate yet): outside
    return settling_time(t[m], outside.astype(float), 0.5)


def _overshoot(data: RunData, window: tuple[float, float], axis: str) -> float:
    _, m = _windowed(data, window)
    return overshoot(_axis_error(data, axis)[m])


_AXIS = MetricParam("choice", "alt", choices=AXES)
#: a required time expression (``events[1].start``), resolved when the scenario loads
_TIME = MetricParam("time", None)
#: a point: north/east as truth.csv's, alt as the scenario's alt_reference (nan: ignore height)
_POINT = {
    "north_m": MetricParam("float", 0.0),
    "east_m": MetricParam("float", 0.0),
    "alt_m": MetricParam("float", math.nan),
}
_AXIS_SIGNED = MetricParam("choice", "alt", choices=("alt", "north", "east"))

METRICS: dict[str, MetricSpec] = {
    spec.name: spec
    for spec in [
        MetricSpec("rmse_alt_m", "float", "m", "RMS altitude error", _rmse_axis("alt")),
        MetricSpec("max_abs_alt_err_m", "float", "m", "largest |altitude error|", _max_axis("alt")),
        MetricSpec(
            "rmse_lateral_m",
            "float",
            "m",
            "RMS horizontal distance to the setpoint",
            _rmse_axis("lateral"),
        ),
        MetricSpec(
            "max_abs_lateral_m",
            "float",
            "m",
            "largest horizontal distance to the setpoint",
            _max_axis("lateral"),
        ),
        MetricSpec(
            "time_to_takeoff_s",
            "float",
            "s",
            "from window start until airborne and above height_m",
            _time_to_takeoff,
            {"height_m": MetricParam("float", 0.1, min=0.0)},
        ),
        MetricSpec(
            "airborne_fraction",
            "float",
            "1",
            "fraction of samples off the ground",
            _airborne_fraction,
        ),
        MetricSpec("time_airborne_s", "float", "s", "time off the ground", _time_airborne),
        MetricSpec("max_tilt_deg", "float", "deg", "largest tilt from level", _max_tilt),
        MetricSpec("crashed", "bool", "", "the crash detector fired", _crashed),
        MetricSpec(
            "failsafe_triggered",
            "bool",
            "",
            "the vehicle left OFFBOARD for a failsafe mode (LAND/HOLD/RTL)",
            _failsafe_triggered,
        ),
        MetricSpec(
            "landed",
            "bool",
            "",
            "on the ground and disarmed at the window's last sample (a completed landing)",
            _landed,
        ),
        MetricSpec(
            "max_abs_speed_mps",
            "float",
            "m/s",
            "largest |velocity| along axis (vertical, north, east)",
            _max_abs_rate,
            {"axis": MetricParam("choice", "vertical", choices=("vertical", "north", "east"))},
        ),
        MetricSpec(
            "settling_time_s",
            "float",
            "s",
            "from window start until |error| stays within band_m to the window end",
            _settling,
            {"band_m": MetricParam("float", 0.05, min=0.0), "axis": _AXIS},
        ),
        MetricSpec(
            "rmse_ratio",
            "float",
            "1",
            "RMS error over the window / RMS error over [baseline_start, baseline_end]",
            _rmse_ratio,
            {"baseline_start": _TIME, "baseline_end": _TIME, "axis": _AXIS},
        ),
        MetricSpec(
            "rmse_recovery_time_s",
            "float",
            "s",
            "from window start to the first span_s stretch with RMS error <= ratio x that of "
            "[baseline_start, baseline_end]",
            _rmse_recovery,
            {
                "baseline_start": _TIME,
                "baseline_end": _TIME,
                "ratio": MetricParam("float", 1.5, min=0.0),
                "span_s": MetricParam("float", 20.0, min=0.0),
                "axis": _AXIS,
            },
        ),
        MetricSpec(
            "delay_settling_time_s",
            "float",
            "s",
            "from window start until fly smp's delay estimate (controller log delay_steps) is "
            "within [low_steps, high_steps] to the window end",
            _delay_settling,
            {
                "low_steps": MetricParam("float", 1.0, min=0.0),
                "high_steps": MetricParam("float", 10.0, min=0.0),
            },
        ),
        MetricSpec(
            "overshoot_m",
            "float",
            "m",
            "largest excursion past the setpoint after the window start",
            _overshoot,
            {"axis": _AXIS_SIGNED},
        ),
        MetricSpec(
            "position_error_m",
            "float",
            "m",
            "distance to the point north_m/east_m/alt_m (alt_m nan: horizontal only); stat max, "
            "rmse or final (the window's last sample)",
            _position_error,
            {**_POINT, "stat": MetricParam("choice", "max", choices=("max", "rmse", "final"))},
        ),
        MetricSpec(
            "arrived",
            "bool",
            "",
            "came within within_m of the point north_m/east_m/alt_m (alt_m nan: horizontally)",
            _arrived,
            {**_POINT, "within_m": MetricParam("float", 0.5, min=0.0)},
        ),
        MetricSpec(
            "mode_seen",
            "bool",
            "",
            "the autopilot was in mode name (truth's mode column) at some sample",
            _mode_seen,
            {"name": MetricParam("choice", "RTL", choices=MODE_CHOICES)},
        ),
        MetricSpec(
            "controller_step_latency_ms",
            "float",
            "ms",
            "controller step latency from its log, else the vehicle's step_latency.csv "
            "(stat: mean, p95, max)",
            _controller_latency,
            {"stat": MetricParam("choice", "max", choices=("mean", "p95", "max"))},
        ),
    ]
}

#: Metrics reported in summary.json for the whole run, whatever the criteria.
DEFAULT_REPORT = (
    "rmse_alt_m",
    "max_abs_alt_err_m",
    "rmse_lateral_m",
    "max_abs_lateral_m",
    "time_to_takeoff_s",
    "airborne_fraction",
    "time_airborne_s",
    "max_tilt_deg",
    "crashed",
    "failsafe_triggered",
    "controller_step_latency_ms",
)


@dataclass(frozen=True)
class MetricValue:
    value: float | bool
    reason: str | None = None  # why it is nan, if it is

    def to_json(self) -> float | bool | None:
        if isinstance(self.value, bool):
            return self.value
        return float(self.value) if math.isfinite(self.value) else None


def evaluate_metric(
    name: str, data: RunData, window: tuple[float, float], params: Mapping[str, Any] | None = None
) -> MetricValue:
    """Compute one registered metric; missing data becomes ``nan`` with a reason."""
    spec = METRICS[name]
    kwargs = {k: p.default for k, p in spec.params.items()}
    kwargs.update(params or {})
    try:
        value = spec.compute(data, window, **kwargs)
    except MissingData as exc:
        return MetricValue(math.nan, str(exc))
    if spec.kind == "bool":
        return MetricValue(bool(value))
    value = float(value)
    return MetricValue(value, None if math.isfinite(value) else "no value in the window")
