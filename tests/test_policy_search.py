"""PI^BB and diagonal CMA-ES improve a quadratic and a point-mass episode cost."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.learning.config import CmaConfig, PiBBConfig
from controllers.learning.pointmass import PointMass, PointMassConfig, fly_hover
from controllers.learning.policy_search import PiBB, optimise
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
