"""The delay T found online (controllers.learning.online_delay) and the learner that takes it
(ExploratoryHebbian.set_config, SensorimotorPrimitive.set_delay): the estimate follows a
changed delay, holds without excitation or evidence, and the EH update credits the new lag."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.learning.config import HebbianConfig
from controllers.learning.hebbian import ExploratoryHebbian
from controllers.learning.online_delay import OnlineDelayConfig, OnlineDelayEstimator
from controllers.learning.primitive import SensorimotorPrimitive, hover_config


def _plant_response(nu: np.ndarray, delays: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """a_t = 45 x (a motor lag over nu_{t-T_t}, nu_{t-T_t-1}) + a slow disturbance + noise: the
    exploration's share of the acceleration is about what the quadrotor shows (r ~ 0.3-0.5)."""
    a = np.zeros(len(nu))
    slow = 0.0
    for t in range(len(nu)):
        d = int(delays[t])
        drive = 0.0
        if t - d >= 0:
            drive += 0.7 * nu[t - d]
        if t - d - 1 >= 0:
            drive += 0.3 * nu[t - d - 1]
        slow = 0.99 * slow + rng.normal(0.0, 0.3)
        a[t] = 45.0 * drive + slow + rng.normal(0.0, 1.5)
    return a


def _run(est: OnlineDelayEstimator, nu: np.ndarray, a: np.ndarray, exploring=True) -> list[int]:
    lags = []
    for t in range(len(nu)):
        est.push(float(a[t]), float(nu[t]), exploring)
        lags.append(est.lag)
    return lags


def test_estimate_follows_a_delay_change_within_the_window() -> None:
    rng = np.random.default_rng(1)
    n, change = 36 * 240, 36 * 120
    nu = rng.normal(0.0, 0.03, n)
    delays = np.where(np.arange(n) < change, 3, 5)
    a = _plant_response(nu, delays, rng)
    est = OnlineDelayEstimator(OnlineDelayConfig(), initial_lag=1)
    lags = _run(est, nu, a)
    assert lags[change - 1] == 3  # found from the wrong initial T within the first two minutes
    after = np.array(lags[change:])
    moved = int(np.argmax(after == 5))
    assert after[moved] == 5 and moved < 36 * 30, moved  # within 30 s of a 20 s window
    assert np.all(after[moved:] == 5)  # and it stays
    assert est.changes[-1][1] == 5
    assert "T = 5" in est.profile()


def test_estimate_holds_without_excitation_or_evidence() -> None:
    rng = np.random.default_rng(2)
    nu = rng.normal(0.0, 0.03, 36 * 60)
    a = _plant_response(nu, np.full(len(nu), 4), rng)
    est = OnlineDelayEstimator(OnlineDelayConfig(), initial_lag=4)
    _run(est, nu, a)
    assert est.lag == 4 and est.peak > 0.2
    # no exploration (the test phase): nothing enters the window, whatever the response does
    junk = rng.normal(0.0, 3.0, 36 * 60)
    assert set(_run(est, np.zeros_like(junk), junk, exploring=False)) == {4}
    # exploration with a response that does not depend on it: never significant, T stays
    est2 = OnlineDelayEstimator(OnlineDelayConfig(), initial_lag=2)
    unrelated = rng.normal(0.0, 1.0, 36 * 120)
    assert set(_run(est2, rng.normal(0.0, 0.03, len(unrelated)), unrelated)) == {2}


def test_one_noisy_reading_does_not_flip_the_estimate() -> None:
    cfg = OnlineDelayConfig(confirm=3)
    assert cfg.every_steps == 36
    rng = np.random.default_rng(3)
    nu = rng.normal(0.0, 0.03, 36 * 90)
    a = _plant_response(nu, np.full(len(nu), 2), rng)
    est = OnlineDelayEstimator(cfg, initial_lag=2)
    _run(est, nu, a)
    assert est.changes == [] and est.lag == 2


def test_a_response_spread_evenly_over_two_lags_does_not_make_them_take_turns() -> None:
    """The motor lag spreads the response over two steps (at 30 ms of latency, lags 3 and 4
    correlate alike): the estimate keeps the T it has instead of flipping between them."""
    rng = np.random.default_rng(6)
    nu = rng.normal(0.0, 0.03, 36 * 300)
    a = np.zeros_like(nu)
    a[3:] += 22.0 * nu[:-3]
    a[4:] += 22.0 * nu[:-4]
    a += rng.normal(0.0, 1.5, len(nu))
    for start in (3, 4):
        est = OnlineDelayEstimator(OnlineDelayConfig(), initial_lag=start)
        _run(est, nu, a)
        assert est.changes == [] and est.lag == start
    est = OnlineDelayEstimator(OnlineDelayConfig(), initial_lag=1)
    _run(est, nu, a)
    assert est.lag in (3, 4) and len(est.changes) == 1


@pytest.mark.parametrize(
    "kwargs", [{"window_s": 0.0}, {"window_s": float("inf")}, {"max_lag": 0}, {"confirm": 0}]
)
def test_bad_configuration_is_refused(kwargs) -> None:
    with pytest.raises(ValueError, match="online delay"):
        OnlineDelayConfig(**kwargs)
    with pytest.raises(ValueError, match=r"outside 1\.\.10"):
        OnlineDelayEstimator(OnlineDelayConfig(), initial_lag=11)


def _learner(lags: tuple[int, ...] | None, delay: int, capacity=None) -> ExploratoryHebbian:
    cfg = HebbianConfig(eta=1e-3, exploration_sigma=0.1, delay_steps=delay, eligibility_lags=lags)
    return ExploratoryHebbian(cfg, 5, 1, np.random.default_rng(0), capacity=capacity)


def test_learner_switched_to_a_new_delay_learns_as_one_built_with_it() -> None:
    """After set_config the update reads the buffered history at the new lags: from the switch
    on, the weight change equals that of a learner built with the new lags from the start (the
    readout is driven by a fixed vector, so both see the same noise, states and rewards)."""
    rng = np.random.default_rng(4)
    states = rng.normal(size=(400, 5))
    rewards = rng.normal(size=400)
    drive = rng.normal(size=5)
    switched = _learner((1, 2), 2, capacity=11)
    fresh = _learner((4, 5), 5, capacity=11)
    w_a, w_b = np.zeros((1, 5)), np.zeros((1, 5))
    for k in range(400):
        if k == 200:
            assert not np.array_equal(w_a, w_b)  # different lags so far
            w_a[...] = w_b
            new = {**_cfg_dict(switched), "delay_steps": 5, "eligibility_lags": (4, 5)}
            switched.set_config(HebbianConfig(**new))
        for eh, w in ((switched, w_a), (fresh, w_b)):
            eh.learn(float(rewards[k]), w)
            eh.explore_scalar(float(drive @ states[k]), states[k])
    assert switched.lags == (4, 5)
    assert np.abs(w_b).max() > 0.0
    np.testing.assert_array_equal(w_a, w_b)


def _cfg_dict(eh: ExploratoryHebbian) -> dict:
    c = eh.config
    return {
        "eta": c.eta, "exploration_sigma": c.exploration_sigma, "delay_steps": c.delay_steps,
        "eligibility_lags": c.eligibility_lags, "anneal_steps": c.anneal_steps,
    }  # fmt: skip


def test_learner_refuses_a_lag_beyond_its_trace() -> None:
    eh = _learner(None, 2)
    with pytest.raises(ValueError, match="capacity >= 6"):
        eh.set_config(HebbianConfig(delay_steps=5))


def test_primitive_set_delay_reaches_learner_and_saved_configuration(tmp_path) -> None:
    cfg = hover_config(n_units=20, delay_steps=1)
    prim = SensorimotorPrimitive(cfg, np.random.default_rng(5), trace_steps=11)
    prim.set_delay(6, (5, 6))
    assert prim.learner.lags == (5, 6)
    path = prim.save(tmp_path / "p.npz")
    loaded = SensorimotorPrimitive.load(path, np.random.default_rng(5))
    assert loaded.config.hebbian.delay_steps == 6
    assert loaded.config.hebbian.eligibility_lags == (5, 6)
