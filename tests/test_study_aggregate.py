"""sitl sweep: classification by the paper's failure modes and aggregation, on synthetic runs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from harness.study.aggregate import (
    FAILURE_MODES,
    SweepRunResult,
    aggregate,
    classify,
    format_report,
    periodicity,
    result_from_summary,
)
from harness.study.cli import build_sweep_doc

SP = 2.0
T = np.arange(0.0, 680.0, 1 / 36)


def summary(passed=True, crashed=False, rmse=0.1, takeoff=30.0, failures=()):
    return {
        "passed": passed,
        "wall_time_s": 12.0,
        "sim_time_s": 680.0,
        "metrics": {"crashed": {"value": crashed}},
        "criteria": [
            {"metric": "time_to_takeoff_s", "value": takeoff, "window_s": [0, 680]},
            {"metric": "rmse_alt_m", "value": rmse, "window_s": [560.0, 680.0]},
        ],
        "failures": list(failures),
    }


def truth(agl):
    return {"time_s": T, "agl_m": agl, "on_ground": (agl < 0.1).astype(float)}


def test_passed_run_has_no_failure_mode():
    r = result_from_summary(summary(), 3, truth=truth(np.full_like(T, SP)), setpoint_m=SP)
    assert r.passed and r.failure_mode is None
    assert r.takeoff_time_s == 0.0 and r.test_rmse_m == 0.1 and r.test_window_s == (560, 680)
    r = result_from_summary(summary(), 3)  # no truth.csv: the take-off criterion's value
    assert r.takeoff_time_s == 30.0


def test_crash_wins():
    s = summary(passed=False, crashed=True, failures=["criterion failed: not crashed"])
    assert classify(s)[0] == "crash"


def test_never_airborne_wrong_sign():
    s = summary(passed=False, rmse=1.94, takeoff=None, failures=["criterion failed: rmse"])
    mode, why = classify(s, **_arrays(np.full_like(T, 0.06)), setpoint_m=SP)
    assert mode == "never_airborne" and "ground" in why


def test_flyaway_through_the_ceiling_is_not_never_airborne():
    # climbed through fly's ceiling at 100 s, landed by it: on the ground for the whole test
    ceiling = "SAFETY: height 10.01 m above ceiling 10 m -> LAND"
    failures = [
        f'controller exited with code 1 mid-run at about t=98.0 s sim; its last line: "fly: '
        f'done (FAILED): {ceiling}; 3551 steps" (see run/controller.log)',
        "criterion failed: airborne_fraction > 0.98 over [events[0].start, end] (value 0)",
        "criterion failed: rmse_alt_m < 0.35 over [events[0].start, end] (value 1.937)",
    ]
    s = summary(passed=False, rmse=1.94, failures=failures)
    agl = np.where(T < 100, np.minimum(T / 10, 10.0), 0.06)
    mode, why = classify(s, **_arrays(agl), setpoint_m=SP)
    assert mode == "flyaway" and "ceiling" in why
    # the same words in a criterion (not the controller's verdict) do not count
    words = [*failures[1:], "criterion failed: above ceiling"]
    s = summary(passed=False, rmse=1.94, failures=words)
    assert classify(s, **_arrays(agl), setpoint_m=SP)[0] == "never_airborne"


def test_autonomous_oscillation_is_periodic():
    agl = SP + 0.8 * np.sin(2 * np.pi * T / 4.0)
    s = summary(passed=False, rmse=0.57, failures=["criterion failed: rmse_alt_m < 0.35"])
    mode, why = classify(s, **_arrays(agl), setpoint_m=SP)
    assert mode == "oscillation" and "periodic" in why
    assert periodicity(agl[T > 560] - SP) > 0.8


def test_noise_is_not_periodic():
    rng = np.random.default_rng(0)
    assert periodicity(rng.normal(size=4000)) < 0.2


def test_recovery_and_process_failures():
    s = summary(passed=False, failures=["criterion failed: settling_time_s(band_m=0.4) < 12"])
    assert classify(s, **_arrays(np.full_like(T, SP)), setpoint_m=SP)[0] == "no_recovery"
    s = summary(passed=False, failures=["controller exited with code 1 mid-run"])
    assert classify(s, **_arrays(np.full_like(T, SP)), setpoint_m=SP)[0] == "process"


def _arrays(agl):
    d = truth(agl)
    return {"t_s": d["time_s"], "agl_m": d["agl_m"], "on_ground": d["on_ground"]}


def test_aggregate_rates_quartiles_modes():
    rs = [SweepRunResult(seed=i, passed=True, test_rmse_m=0.1 * (i + 1), takeoff_time_s=20.0 + i,
                    wall_time_s=10.0) for i in range(8)]  # fmt: skip
    rs += [SweepRunResult(seed=8, passed=False, failure_mode="crash", test_rmse_m=None)]
    rs += [SweepRunResult(seed=9, passed=False, failure_mode="oscillation", test_rmse_m=math.inf)]
    agg = aggregate(rs, wall_time_s=50.0)
    assert agg["runs"] == 10 and agg["passed"] == 8 and agg["success_rate"] == pytest.approx(0.8)
    assert agg["test_rmse_m"]["n"] == 8 and agg["test_rmse_m"]["median"] == pytest.approx(0.45)
    assert agg["failure_modes"]["crash"] == 1 and agg["failure_modes"]["oscillation"] == 1
    assert set(agg["failure_modes"]) == set(FAILURE_MODES)
    text = format_report(agg)
    assert "8/10 (80 %)" in text and "crash 1" in text
    # JSON-clean: no inf / nan
    json.dumps([r.to_json() for r in rs], allow_nan=False)


def test_sweep_doc_shape():
    rs = [SweepRunResult(seed=0, passed=True, test_rmse_m=0.1).to_json()]
    doc = build_sweep_doc("hover", "s.toml", 680.0, [0], 2, None, rs, 3.0, [])
    assert doc["aggregate"]["success_rate"] == 1.0 and doc["runs"][0]["seed"] == 0
    json.dumps(doc, allow_nan=False)


def test_lateral_scenario_scores_lateral_rmse():
    s = summary()
    s["criteria"] = [{"metric": "rmse_lateral_m", "value": 0.26, "window_s": [509.0, 600.0]}]
    r = result_from_summary(s, 1)
    assert r.test_rmse_m == 0.26 and r.test_window_s == (509.0, 600.0)


def test_failed_recovery_is_not_called_oscillation():
    agl = SP + 0.32 * np.sign(np.sin(T / 3.0))  # large error, but the RMSE criterion passed
    s = summary(passed=False, failures=["criterion failed: settling_time_s(band_m=0.4) < 12"])
    assert classify(s, **_arrays(agl), setpoint_m=SP)[0] == "no_recovery"


def test_takeoff_is_the_first_sustained_clearance():
    agl = np.full_like(T, 0.06)
    agl[(T > 3) & (T < 4)] = 0.5  # a hop during the bump
    agl[T > 30] = 2.0
    r = result_from_summary(summary(), 0, truth=truth(agl), setpoint_m=SP)
    assert r.takeoff_time_s == pytest.approx(30.0, abs=0.05)


def test_figure_perturbation_spans_come_from_the_summary_events():
    """Fig. 3/4 mark each halt over its whole duration (summary.json events carry end_s)."""
    from harness.study.figures import _perturbations

    events = [
        {"type": "marker", "t_s": 560.6, "end_s": 560.6},
        {"type": "controller_pause", "t_s": 590.0, "end_s": 593.0},
        {"type": "controller_stop", "t_s": 620.0, "end_s": 622.5},
    ]
    assert _perturbations(events) == [(590.0, 593.0), (620.0, 622.5)]
