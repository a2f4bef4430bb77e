"""The adaptation criteria's metrics on synthetic runs with known answers: rmse_recovery_time_s,
rmse_ratio (a hover against its own RMS error before a change) and delay_settling_time_s
(fly smp's delay estimate settling in a band), and the error for a missing baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_scenario_metrics import DURATION, HZ, data_of, synthetic, value

from harness.scenario import parse_criterion
from harness.scenario.criteria import CriterionSyntaxError
from harness.scenario.recovery import recovery_time


def _noisy_hover(t: np.ndarray) -> np.ndarray:
    """2 m with a 0.1 m RMS wobble, down to the ground at 30 s, back at 50 s, then a 0.12 m
    RMS wobble (within 1.5x of before)."""
    wobble = 0.1 * math.sqrt(2.0) * np.sin(2 * np.pi * 0.5 * t)
    alt = 2.0 + wobble
    alt = np.where((t >= 30.0) & (t < 50.0), 0.05, alt)
    return np.where(t >= 50.0, 2.0 + 1.2 * wobble, alt)


def test_recovery_time_is_the_start_of_the_first_good_stretch():
    t = np.arange(0.0, 100.0, 1 / HZ)
    err = np.where(t < 40.0, 1.0, 0.05)  # the window starts at the change
    assert recovery_time(t, err, 10.0, 0.06) == pytest.approx(40.0, abs=0.01)
    assert 39.0 < recovery_time(t, err, 10.0, 0.1) < 40.0  # an RMS: a bad sample or two may be in
    assert math.isnan(recovery_time(t, err, 10.0, 0.01))  # never that good
    assert math.isnan(recovery_time(t[:100], err[:100], 10.0, 0.1))  # shorter than a stretch
    assert recovery_time(t, np.zeros_like(t), 10.0, 0.0) == 0.0


def test_recovery_and_ratio_against_the_hover_before_the_change():
    data = data_of(synthetic(alt_fn=_noisy_hover))
    base = dict(baseline_start=10.0, baseline_end=30.0)
    rec = value("rmse_recovery_time_s", data, (30.0, DURATION), **base, ratio=1.5, span_s=10.0)
    assert rec == pytest.approx(20.0, abs=0.1)
    ratio = value("rmse_ratio", data, (55.0, DURATION), **base, axis="alt")
    assert ratio == pytest.approx(1.2, abs=0.02)
    # a stricter ratio than the hover after the change reaches: no recovery, and the criterion
    # fails with "no value"
    crit = parse_criterion(
        "rmse_recovery_time_s(baseline_start=10, baseline_end=30, ratio=1.1, span_s=10) < 60"
        " over [30, end]",
        duration_s=DURATION,
    )
    result = crit.evaluate(data)
    assert not result.passed and result.reason == "no value in the window"
    # a baseline window with no error cannot scale anything: nan with the reason
    flat = data_of(synthetic())
    assert math.isnan(value("rmse_ratio", flat, (50.0, 90.0), **base, axis="alt"))


def test_baseline_windows_from_event_times():
    crit = parse_criterion(
        "rmse_ratio(baseline_start=events[0].start - 20, baseline_end=events[0].start) < 1.5"
        " over [events[0].start + 20, end]",
        duration_s=DURATION,
        events=[(30.0, 30.0)],
    )
    assert crit.params == {"baseline_start": 10.0, "baseline_end": 30.0}
    assert crit.window == (50.0, DURATION)
    assert crit.evaluate(data_of(synthetic(alt_fn=_noisy_hover))).passed


@pytest.mark.parametrize("metric", ["rmse_ratio", "rmse_recovery_time_s"])
def test_a_missing_baseline_is_a_syntax_error_that_says_what_to_write(metric):
    with pytest.raises(CriterionSyntaxError, match=rf"{metric} needs baseline_start=\.\.\."):
        parse_criterion(f"{metric}(baseline_end=30) < 1.5", duration_s=DURATION)


def _controller(delay: np.ndarray) -> dict[str, np.ndarray]:
    return {"t_s": np.arange(delay.size) / HZ, "delay_steps": delay}


def test_delay_settling_time_reads_fly_smps_delay_column():
    t = np.arange(0.0, DURATION, 1 / HZ)
    delay = np.where(t < 5.0, np.nan, np.where(t < 40.0, 3.0, np.where(t < 52.0, 4.0, 5.0)))
    delay[(t >= 60.0) & (t < 61.0)] = 6.0  # a flicker inside the band
    data = data_of(synthetic(), controller=_controller(delay))
    assert value("delay_settling_time_s", data, (10.0, 40.0), low_steps=3, high_steps=4) == 0.0
    got = value("delay_settling_time_s", data, (40.0, DURATION), low_steps=5, high_steps=6)
    assert got == pytest.approx(12.0, abs=1 / HZ)
    # never reaching the band, or no estimate at all yet: nan
    assert math.isnan(value("delay_settling_time_s", data, (40.0, DURATION), low_steps=7))
    assert math.isnan(value("delay_settling_time_s", data, (0.0, 4.0), low_steps=1))
    assert math.isnan(value("delay_settling_time_s", data_of(synthetic()), (0.0, 10.0)))
