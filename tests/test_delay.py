"""Delay estimation by cross-correlation recovers known lags."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.learning.delay import bump_sequence, estimate_delay, lagged_correlations
from controllers.learning.pointmass import PointMass, PointMassConfig


@pytest.mark.parametrize("lag", [2, 3, 5])
def test_recovers_lag_of_noisy_lagged_system(lag: int) -> None:
    rng = np.random.default_rng(lag)
    cmd = bump_sequence(300, rng, base=0.6, amplitude=0.1)
    # response: a low-passed, lagged, scaled copy plus sensor noise of the same size as the signal
    response = np.zeros_like(cmd)
    state = 0.0
    for t in range(lag, len(cmd)):
        state = 0.3 * state + 0.7 * (cmd[t - lag] - 0.6)
        response[t] = 4.0 * state
    response += rng.normal(0.0, 0.2, len(cmd))
    est = estimate_delay(cmd, response)
    assert est.lag == lag
    assert est.sign == 1.0
    assert est.correlations.shape == (10,)
    assert est.peak == np.nanmax(np.abs(est.correlations))
    assert f"T = {lag}" in est.profile()


def test_negative_gain_found_with_absolute_and_not_with_signed() -> None:
    rng = np.random.default_rng(0)
    cmd = bump_sequence(400, rng, amplitude=1.0)
    response = np.zeros_like(cmd)
    response[3:] = -cmd[:-3]
    response += rng.normal(0, 0.1, len(cmd))
    est = estimate_delay(cmd, response)
    assert est.lag == 3 and est.sign == -1.0
    assert estimate_delay(cmd, response, absolute=False).lag != 3


def test_lag_zero_is_excluded() -> None:
    cmd = bump_sequence(200, np.random.default_rng(1))
    est = estimate_delay(cmd, cmd.copy())  # instantaneous response
    assert est.lags[0] == 1
    assert est.peak < 0.5


@pytest.mark.parametrize("plant_lag", [0, 1, 2])
def test_point_mass_delay_is_lag_plus_one_sample(plant_lag: int) -> None:
    plant = PointMass(PointMassConfig.quad_hover(lag_steps=plant_lag), np.random.default_rng(0))
    plant.reset(2.0)
    cmd = bump_sequence(250, np.random.default_rng(2), base=0.65, amplitude=0.1)
    observed = [0.0]  # what the controller sees at tick t: the acceleration of step t - 1
    for u in cmd[:-1]:
        observed.append(plant.step(u)[2][0])
    assert estimate_delay(cmd, np.array(observed)).lag == plant_lag + 1


def test_bump_sequence_hold_and_clip() -> None:
    seq = bump_sequence(
        10, np.random.default_rng(0), base=0.5, amplitude=1.0, hold_steps=3, low=0.0, high=1.0
    )
    assert seq.shape == (10,)
    assert np.all(seq[0:3] == seq[0]) and np.all(seq[3:6] == seq[3])
    assert seq.min() >= 0.0 and seq.max() <= 1.0


def test_errors() -> None:
    with pytest.raises(ValueError):
        estimate_delay(np.ones(50), np.ones(50))
    with pytest.raises(ValueError):
        lagged_correlations(np.ones(5), np.ones(6), np.arange(1, 3))


def test_significance_separates_a_real_lag_from_noise() -> None:
    rng = np.random.default_rng(4)
    cmd = bump_sequence(180, rng, base=0.6, amplitude=0.15)
    unrelated = rng.normal(0.0, 1.0, len(cmd))
    lagged = np.concatenate([[0.0], cmd[:-1] - 0.6]) + rng.normal(0.0, 0.05, len(cmd))
    noise_est = estimate_delay(cmd, unrelated, absolute=False)
    real_est = estimate_delay(cmd, lagged, absolute=False)
    assert noise_est.n_samples == real_est.n_samples == 180
    assert not noise_est.significant()
    assert real_est.significant() and real_est.lag == 1
