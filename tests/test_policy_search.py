"""PI^BB and diagonal CMA-ES improve a quadratic and a point-mass episode cost."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.learning.config import CmaConfig, PiBBConfig
from controllers.learning.pointmass import PointMass, PointMassConfig, fly_hover
from controllers.learning.policy_search import PiBB, ReadoutSubspace, optimise
from controllers.learning.primitive import SensorimotorPrimitive, hover_config
from controllers.learning.rewards import episode_cost


def quadratic(center: np.ndarray):
    scales = np.linspace(1.0, 5.0, center.size)
    return lambda theta: float(np.sum(scales * (theta - center) ** 2))


def test_pibb_weights_formula() -> None:
    w = PiBB.weights(np.array([1.0, 2.0, 3.0]), h=10.0)
    expected = np.exp([0.0, -5.0, -10.0])
    np.testing.assert_allclose(w, expected / expected.sum())
    np.testing.assert_allclose(PiBB.weights(np.array([2.0, 2.0])), [0.5, 0.5])


def test_pibb_improves_quadratic() -> None:
    rng = np.random.default_rng(0)
    center = rng.normal(size=10)
    cost = quadratic(center)
    opt = PiBB(np.zeros(10), PiBBConfig(population=15, sigma0=0.5, sigma_decay=0.97), rng)
    start = cost(opt.mean)
    trace = optimise(opt, cost, n_updates=80)
    assert trace[-1] < 0.02 * start
    assert opt.sigma < 0.5
    with pytest.raises(RuntimeError):
        opt.tell([0.0] * 15)


def test_cma_diagonal_improves_quadratic() -> None:
    pytest.importorskip("cma")
    from controllers.learning.policy_search import DiagonalCma

    rng = np.random.default_rng(1)
    center = rng.normal(size=20)
    cost = quadratic(center)
    opt = DiagonalCma(np.zeros(20), CmaConfig(sigma0=0.3), rng)
    assert opt.population == 4 + int(3 * np.log(20))
    start = cost(opt.mean)
    optimise(opt, cost, n_updates=60, evaluate_mean=False)
    assert cost(opt.mean) < 0.01 * start


def test_pibb_refines_point_mass_hover_readout() -> None:
    """Warm start from an EH readout (short learning) detuned to 70 % gain, which hovers too
    low; PI^BB on 10 s episodes (common random numbers: every episode uses the same seeds)
    brings the altitude cost down. sigma0 0.005 ~ 0.3 of the mean |weight|."""
    cfg = hover_config(n_units=20, learning_s=60.0, testing_s=0.0, washout_steps=100)
    prim = SensorimotorPrimitive(cfg, np.random.default_rng(3))
    plant = PointMass(PointMassConfig.quad_hover(), np.random.default_rng(4))
    fly_hover(prim, plant, 1.0, prim.schedule.end)
    theta0 = 0.7 * prim.get_params()

    def cost(theta: np.ndarray) -> float:
        p = SensorimotorPrimitive(cfg, np.random.default_rng(3))
        p.set_params(theta)
        p.freeze()
        plant = PointMass(PointMassConfig.quad_hover(), np.random.default_rng(5))
        plant.reset(1.0)
        alt = fly_hover(p, plant, 1.0, n_steps=360).altitude[100:]
        return episode_cost(alt, 1.0, crashed=bool(np.any(alt <= 0.0)))

    opt = PiBB(theta0, PiBBConfig(population=10, sigma0=0.005), np.random.default_rng(6))
    start = cost(theta0)
    trace = optimise(opt, cost, n_updates=5)
    assert trace[-1] < 0.5 * start


def _states_with_known_code(rng: np.random.Generator, t: int = 4000, n: int = 30):
    """States r (T, N) that carry a slow signal s (T,) linearly, plus noise and a constant part
    (as bias-driven reservoir units do)."""
    s = np.sin(np.linspace(0.0, 40.0, t)) + 0.3 * rng.standard_normal(t)
    mix = rng.normal(size=n)
    r = 0.4 + 0.2 * np.outer(s, mix) + 0.05 * rng.standard_normal((t, n))
    return r, s


def test_readout_subspace_directions_mean_what_they_say():
    rng = np.random.default_rng(11)
    r, s = _states_with_known_code(rng)
    theta0 = rng.normal(scale=0.01, size=r.shape[1])
    sub = ReadoutSubspace.from_states(
        theta0, r, {"alt": s}, {"bias": 0.002, "alt": 0.05}, ridge=1e-3
    )
    assert sub.names == ("bias", "alt") and sub.dim == 2
    np.testing.assert_array_equal(sub.theta([0.0, 0.0]), theta0)  # warm start: c = 0
    base = r @ theta0
    # bias: +0.002 at the mean state per unit, and about that at every state
    d_bias = r @ sub.theta([1.0, 0.0]) - base
    assert d_bias.mean() == pytest.approx(0.002, rel=0.02)
    assert r.mean(axis=0) @ (sub.theta([1.0, 0.0]) - theta0) == pytest.approx(0.002)
    # alt: 0.05 x the decoded deviation of s, nearly independent of the bias
    d_alt = r @ sub.theta([0.0, 1.0]) - base
    assert np.corrcoef(d_alt, s)[0, 1] > 0.9
    slope = np.polyfit(s - s.mean(), d_alt, 1)[0]
    assert 0.04 < slope < 0.05  # ridge shrinks the decoder a little, never flips it
    assert abs(d_alt.mean()) < 0.002


def test_readout_subspace_of_a_second_output_leaves_the_first_alone():
    rng = np.random.default_rng(12)
    r, s = _states_with_known_code(rng, n=10)
    theta0 = np.zeros(20)  # W_out 2 x 10, flattened row by row
    sub = ReadoutSubspace.from_states(theta0, r, {"x": s}, {"x": 1.0}, n_outputs=2, output=1)
    theta = sub.theta([3.0])
    assert np.all(theta[:10] == 0.0) and np.any(theta[10:] != 0.0)


def test_readout_subspace_rejects_what_does_not_fit():
    r = np.ones((50, 4))
    with pytest.raises(ValueError, match="no target for direction 'vel'"):
        ReadoutSubspace.from_states(np.zeros(4), r, {}, {"vel": 0.01})
    with pytest.raises(ValueError, match="target 'alt' has 3 rows, states 50"):
        ReadoutSubspace.from_states(np.zeros(4), r, {"alt": np.zeros(3)}, {"alt": 0.01})
    with pytest.raises(ValueError, match="theta0 has 5 entries, expected 1 x 4"):
        ReadoutSubspace.from_states(np.zeros(5), r, {}, {"bias": 0.01})
    with pytest.raises(ValueError, match="basis rows must have theta0's 4 entries"):
        ReadoutSubspace(np.zeros(4), np.zeros((2, 3)))
    sub = ReadoutSubspace(np.zeros(4), np.eye(4)[:2], ["a", "b"])
    with pytest.raises(ValueError, match=r"expected 2 coordinates \(a, b\), got 3"):
        sub.theta([1.0, 2.0, 3.0])
