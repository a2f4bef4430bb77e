"""Ridge and RLS/FORCE readouts."""

from __future__ import annotations

import numpy as np

from controllers.learning.config import ReservoirConfig
from controllers.learning.regression import RecursiveLeastSquares, force_learner, ridge_fit
from controllers.learning.reservoir import Reservoir


def test_ridge_recovers_known_linear_readout() -> None:
    rng = np.random.default_rng(0)
    states = np.tanh(rng.normal(size=(2000, 30)))
    w_true = rng.normal(size=(2, 30))
    targets = states @ w_true.T + rng.normal(0, 1e-3, (2000, 2))
    w = ridge_fit(states, targets, ridge=1e-6)
    np.testing.assert_allclose(w, w_true, atol=1e-2)
    # offset handling and washout rows
    w1 = ridge_fit(states, targets[:, 0] + 0.5, ridge=1e-6, offset=0.5, washout=100)
    np.testing.assert_allclose(w1[0], w_true[0], atol=1e-2)


def test_rls_converges_to_least_squares() -> None:
    rng = np.random.default_rng(1)
    w_true = rng.normal(size=(1, 20))
    rls = RecursiveLeastSquares(20, 1, alpha=1.0)
    errors = []
    for _ in range(1500):
        r = np.tanh(rng.normal(size=20))
        errors.append(abs(rls.update(r, w_true @ r + rng.normal(0, 1e-3))[0]))
    np.testing.assert_allclose(rls.W, w_true, atol=1e-2)
    assert np.mean(errors[-100:]) < 0.01 < np.mean(errors[:20])


def test_rls_forgetting_tracks_a_change() -> None:
    rng = np.random.default_rng(2)
    w_a, w_b = rng.normal(size=(1, 10)), rng.normal(size=(1, 10))
    rls = RecursiveLeastSquares(10, 1, forgetting=0.98)
    for w_true in (w_a, w_b):
        for _ in range(600):
            r = rng.normal(size=10)
            rls.update(r, w_true @ r)
    np.testing.assert_allclose(rls.W, w_b, atol=1e-3)


def test_force_learns_reservoir_readout_online() -> None:
    """FORCE on a driven reservoir: learn to output a lagged copy of its input."""
    res = Reservoir(
        ReservoirConfig(n_units=50, n_inputs=1, state_noise=0.0), np.random.default_rng(3)
    )
    force = force_learner(50, 1, alpha=1.0)
    res.W_out = force.W  # the reservoir reads the learner's array, updated in place
    t = np.arange(3000)
    u = np.sin(0.05 * t) + 0.5 * np.sin(0.13 * t)
    errs = []
    for k in range(1, len(t)):
        res.step(np.array([u[k]]))
        errs.append(abs(force.update(res.r, u[k - 1])[0]))
    assert np.mean(errs[-200:]) < 0.05
    assert np.mean(errs[-200:]) < 0.1 * np.mean(np.abs(u))


def test_ridge_fits_teacher_forced_demonstration() -> None:
    """Imitation: record states under teacher forcing, fit, then run closed loop."""
    cfg = ReservoirConfig(n_units=60, n_inputs=1, n_outputs=1, state_noise=0.0)
    res = Reservoir(cfg, np.random.default_rng(4))
    t = np.arange(1500)
    u = np.sin(0.04 * t)[:, None]
    teacher = (0.5 * np.cos(0.04 * t))[:, None]  # a phase-shifted "demonstration"
    states = res.run_teacher_forced(u, teacher)
    res.W_out = ridge_fit(states, teacher, ridge=1e-6, washout=100)
    fitted = states[100:] @ res.W_out.T
    assert np.sqrt(np.mean((fitted - teacher[100:]) ** 2)) < 0.02
