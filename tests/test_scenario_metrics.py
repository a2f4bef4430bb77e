"""Metrics and criteria on synthetic truth data with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.scenario import RunData, SetpointSchedule, evaluate_metric, parse_criterion
from harness.scenario.criteria import CriterionSyntaxError
from harness.scenario.metrics import (
    overshoot,
    read_csv_columns,
    rmse,
    settling_time,
    tilt_deg,
)

HZ = 36.0
DURATION = 90.0


def synthetic(
    alt_fn=lambda t: np.full_like(t, 2.0),
    north_fn=lambda t: np.zeros_like(t),
    east_fn=lambda t: np.zeros_like(t),
    **extra,
) -> dict[str, np.ndarray]:
    t = np.arange(0, DURATION + 1e-9, 1 / HZ)
    alt = alt_fn(t)
    cols = {
        "time_s": t,
        "north_m": north_fn(t),
        "east_m": east_fn(t),
        "down_m": -alt,
        "alt_m": alt,
        "agl_m": alt.copy(),
        "roll_rad": np.zeros_like(t),
        "pitch_rad": np.zeros_like(t),
        "on_ground": (alt < 0.01).astype(float),
        "crashed": np.zeros_like(t),
        "mode": np.array(["OFFBOARD"] * t.size),
        "event": np.array([""] * t.size),
    }
    cols.update({k: (v(t) if callable(v) else v) for k, v in extra.items()})
    return cols


def data_of(cols, setpoints=None, controller=None) -> RunData:
    return RunData(cols, setpoints or SetpointSchedule.constant(2.0), DURATION, controller)


def value(name, data, window=(0.0, DURATION), **params):
    return evaluate_metric(name, data, window, params).value


def test_pure_helpers():
    assert rmse(np.array([3.0, -3.0, 3.0, -3.0])) == 3.0
    assert math.isnan(rmse(np.array([])))
    assert tilt_deg(np.radians(30.0), 0.0) == pytest.approx(30.0)
    assert tilt_deg(np.radians(3.0), np.radians(4.0)) == pytest.approx(5.0, abs=0.01)
    t = np.arange(10.0)
    assert settling_time(t, np.array([5, 4, 3, 2, 0.5, 0.1, 0, 0, 0, 0.0]), 1.0) == 4.0
    assert math.isnan(settling_time(t, np.ones(10) * 2, 1.0))
    assert overshoot(np.array([-1.0, -0.5, 0.2, 0.1, 0.0])) == pytest.approx(0.2)
    assert overshoot(np.array([1.0, 0.5, -0.3, 0.0])) == pytest.approx(0.3)


def test_rmse_alt_with_known_sine():
    amp = 0.04
    data = data_of(synthetic(alt_fn=lambda t: 2.0 + amp * np.sin(2 * np.pi * t / 3.0)))
    # whole periods: RMS of a sine = amp / sqrt(2)
    assert value("rmse_alt_m", data, (30.0, 90.0)) == pytest.approx(amp / math.sqrt(2), rel=1e-3)
    assert value("max_abs_alt_err_m", data, (30.0, 90.0)) == pytest.approx(amp, rel=1e-3)


def test_alt_reference_agl_or_origin():
    cols = synthetic(alt_fn=lambda t: np.full_like(t, 1.94), agl_m=lambda t: np.full_like(t, 2.01))
    assert value("rmse_alt_m", data_of(cols)) == pytest.approx(0.01)  # default: AGL
    origin = RunData(cols, SetpointSchedule.constant(2.0), DURATION, alt_reference="origin")
    assert value("rmse_alt_m", origin) == pytest.approx(0.06)
    del cols["alt_m"]
    assert value("rmse_alt_m", origin) == pytest.approx(0.06)  # from down_m
    del cols["agl_m"]
    assert value("rmse_alt_m", data_of(cols)) == pytest.approx(0.06)  # no AGL column: origin


def test_lateral_metrics():
    data = data_of(
        synthetic(north_fn=lambda t: np.full_like(t, 0.03), east_fn=lambda t: np.full_like(t, 0.04))
    )
    assert value("rmse_lateral_m", data) == pytest.approx(0.05)
    assert value("max_abs_lateral_m", data) == pytest.approx(0.05)
    sp = SetpointSchedule.constant(2.0, north_m=0.03, east_m=0.04)
    assert value("max_abs_lateral_m", data_of(data.truth, sp)) == pytest.approx(0.0, abs=1e-12)


def test_windows_select_samples():
    # error of 1 m only in [40, 50]
    data = data_of(synthetic(alt_fn=lambda t: 2.0 + ((t >= 40) & (t <= 50)).astype(float)))
    assert value("max_abs_alt_err_m", data, (0.0, 39.9)) == 0.0
    assert value("max_abs_alt_err_m", data, (30.0, 90.0)) == 1.0
    assert math.isnan(value("rmse_alt_m", data, (90.5, 91.0)))


def test_setpoint_schedule_steps():
    sp = SetpointSchedule.from_rows([(0, 1.0, 0, 0), (45, 3.0, 0, 0)])
    data = data_of(synthetic(alt_fn=lambda t: np.where(t < 45, 1.0, 3.0)), sp)
    assert value("max_abs_alt_err_m", data) == pytest.approx(0.0, abs=1e-12)


def takeoff_profile(t):
    # on the ground until 5 s, then climbs at 0.5 m/s to 2 m (at 9 s), overshoots to 2.2 at 10 s,
    # settles back to 2.0 at 12 s
    alt = np.clip((t - 5.0) * 0.5, 0.0, 2.0)
    bump = np.interp(t, [9, 10, 12], [0, 0.2, 0])
    return alt + bump


def test_takeoff_airborne_settling_overshoot():
    data = data_of(synthetic(alt_fn=takeoff_profile))
    assert value("time_to_takeoff_s", data) == pytest.approx(5.2, abs=1 / HZ + 1e-9)
    assert value("time_to_takeoff_s", data, height_m=1.0) == pytest.approx(7.0, abs=1 / HZ + 1e-9)
    assert value("airborne_fraction", data, (10.0, 90.0)) == 1.0
    assert value("airborne_fraction", data) == pytest.approx(85 / 90, abs=0.01)
    assert value("time_airborne_s", data) == pytest.approx(85.0, abs=0.05)
    assert value("overshoot_m", data, (6.0, 90.0)) == pytest.approx(0.2, abs=1e-3)
    assert value("settling_time_s", data, (6.0, 90.0), band_m=0.05) == pytest.approx(
        5.5, abs=2 / HZ
    )  # error 0.1 * (12 - t) enters the 5 cm band at 11.5 s


def test_never_takes_off_is_nan_with_reason():
    data = data_of(synthetic(alt_fn=lambda t: np.zeros_like(t)))
    mv = evaluate_metric("time_to_takeoff_s", data, (0.0, DURATION))
    assert math.isnan(mv.value) and mv.reason
    assert value("airborne_fraction", data) == 0.0


def test_tilt_crash_failsafe():
    roll = lambda t: np.where((t > 20) & (t < 21), np.radians(12.0), 0.0)  # noqa: E731
    crashed = lambda t: (t >= 60).astype(float)  # noqa: E731
    data = data_of(synthetic(roll_rad=roll, crashed=crashed))
    assert value("max_tilt_deg", data) == pytest.approx(12.0)
    assert value("crashed", data) is True
    assert value("crashed", data, (0.0, 59.0)) is False
    assert value("failsafe_triggered", data) is False
    modes = lambda t: np.where(t < 3, "POSCTL", np.where(t < 40, "OFFBOARD", "LAND"))  # noqa: E731
    data = data_of(synthetic(mode=modes))
    assert value("failsafe_triggered", data) is True
    assert value("failsafe_triggered", data, (0.0, 39.0)) is False
    # LAND before ever flying offboard is not a failsafe
    data = data_of(synthetic(mode=lambda t: np.where(t < 40, "LAND", "OFFBOARD")))
    assert value("failsafe_triggered", data) is False
    # an event label is enough
    ev = lambda t: np.where(np.isclose(t, 30.0), "failsafe:land", "")  # noqa: E731
    assert value("failsafe_triggered", data_of(synthetic(event=ev))) is True


def test_failsafe_from_numeric_px4_custom_mode():
    offboard, land = 6 << 16, (4 << 16) | (6 << 24)
    data = data_of(synthetic(mode=lambda t: np.where(t < 50, offboard, land).astype(float)))
    assert value("failsafe_triggered", data) is True


def test_controller_latency_from_log():
    t = np.arange(0, 90, 1 / HZ)
    lat = np.full_like(t, 0.2)
    lat[100] = 3.0
    data = data_of(synthetic(), controller={"time_s": t, "step_latency_ms": lat})
    assert value("controller_step_latency_ms", data) == pytest.approx(3.0)
    assert value("controller_step_latency_ms", data, stat="mean") == pytest.approx(
        0.2 + 2.8 / t.size
    )
    mv = evaluate_metric("controller_step_latency_ms", data_of(synthetic()), (0.0, DURATION))
    assert math.isnan(mv.value) and "controller" in mv.reason


def test_missing_column_is_nan_with_reason():
    cols = synthetic()
    del cols["crashed"]
    mv = evaluate_metric("crashed", data_of(cols), (0.0, DURATION))
    assert math.isnan(mv.value) and "crashed" in mv.reason


# ------------------------------------------------------------------------------ criteria


def crit(text, events=()):
    return parse_criterion(text, duration_s=DURATION, events=events)


def test_criteria_parse_shapes():
    c = crit("rmse_alt_m < 0.05 over [30, 90]")
    assert (c.metric, c.op, c.threshold, c.window) == ("rmse_alt_m", "<", 0.05, (30.0, 90.0))
    c = crit("airborne_fraction > 0.9 over [10, end] s")
    assert c.window == (10.0, 90.0)
    c = crit("not crashed")
    assert c.op is None and c.expect is False and c.window == (0.0, 90.0)
    c = crit("failsafe_triggered")
    assert c.expect is True
    c = crit("rmse_alt_m over [start, 5] <= 1e-2")
    assert c.window == (0.0, 5.0) and c.op == "<=" and c.threshold == 0.01
    c = crit(
        "settling_time_s(band_m=0.1, axis=lateral) < 3 over [events[0].end + 1, end - 5]",
        events=[(10.0, 12.0)],
    )
    assert c.params == {"band_m": 0.1, "axis": "lateral"} and c.window == (13.0, 85.0)
    c = crit(
        "overshoot_m(axis='north') < 0.3 over [events[0].start, events[0].start+10]",
        events=[(10.0, 12.0)],
    )
    assert c.window == (10.0, 20.0) and c.params == {"axis": "north"}


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("", "empty"),
        ("rmse_alt_m", "expected a comparison"),
        ("crashed < 1", "true/false"),
        ("not rmse_alt_m < 1", "'not' applies"),
        ("rmse_alt_mm < 1", "unknown metric 'rmse_alt_mm'"),
        ("rmse_alt_m < 0.05 over [30, 100]", "inside the run"),
        ("rmse_alt_m < 0.05 over [50, 30]", "before its end"),
        ("rmse_alt_m < 0.05 over [30 90]", "','"),
        ("rmse_alt_m < high", "threshold"),
        ("rmse_alt_m < 1 over [0, 5] over [0, 6]", "end of criterion"),
        ("rmse_alt_m over [0, 5] < 1 over [0, 6]", "only one window"),
        ("settling_time_s(band=1) < 2", "no parameter 'band'"),
        ("settling_time_s(axis=up) < 2", "one of alt"),
        ("settling_time_s(band_m=-1) < 2", ">= 0"),
        ("settling_time_s(band_m=1, band_m=2) < 2", "twice"),
        ("rmse_alt_m < 1 over [events[3].end, end]", "no event 3"),
        ("rmse_alt_m < 1 over [events[0].middle, end]", "'start' or 'end'"),
        ("rmse_alt_m < 1 $", "unexpected character"),
        ("rmse_alt_m < inf", "threshold"),
    ],
)
def test_criteria_errors(text, words):
    with pytest.raises(CriterionSyntaxError) as info:
        crit(text, events=[(10.0, 12.0)])
    assert words in info.value.message


def test_criteria_evaluate_verdicts():
    data = data_of(synthetic(alt_fn=lambda t: 2.0 + 0.04 * np.sin(t)))
    r = crit("rmse_alt_m < 0.05 over [30, 90]").evaluate(data)
    assert r.passed and r.to_json()["verdict"] == "pass"
    r = crit("rmse_alt_m < 0.01 over [30, 90]").evaluate(data)
    assert not r.passed and r.to_json()["threshold"] == 0.01
    assert crit("not crashed").evaluate(data).passed
    assert not crit("crashed").evaluate(data).passed
    r = crit("time_to_takeoff_s(height_m=5) < 10").evaluate(data)
    assert not r.passed and r.reason and r.to_json()["value"] is None


def test_read_csv_columns_mixed_and_truncated(tmp_path):
    p = tmp_path / "truth.csv"
    p.write_text("time_s,alt_m,mode,event\n0.0,0.0,POSCTL,\n0.1,0.5,OFFBOARD,armed\n0.2,0.")
    cols = read_csv_columns(p)
    assert list(cols["time_s"]) == [0.0, 0.1]
    assert cols["mode"].dtype.kind == "U" and list(cols["event"]) == ["", "armed"]
    (tmp_path / "empty.csv").write_text("")
    assert read_csv_columns(tmp_path / "empty.csv") == {}
