"""SensorimotorPrimitive: determinism, phases, save -> load -> fly frozen."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.learning.config import PrimitiveConfig, from_json, to_json
from controllers.learning.pointmass import PointMass, PointMassConfig, fly_hover
from controllers.learning.primitive import SensorimotorPrimitive, hover_config
from controllers.learning.schedule import LearningPhase


def test_config_json_round_trip() -> None:
    cfg = hover_config(n_units=20, learning_s=12.0)
    assert from_json(PrimitiveConfig, to_json(cfg)) == cfg
    with pytest.raises(ValueError, match="unknown field"):
        from_json(PrimitiveConfig, '{"bogus": 1}')
    with pytest.raises(ValueError, match="input_scales"):
        PrimitiveConfig(input_scales=(1.0,))


def test_same_seed_same_flight() -> None:
    logs = []
    for _ in range(2):
        cfg = hover_config(n_units=20, learning_s=20.0, testing_s=5.0)
        prim = SensorimotorPrimitive(cfg, np.random.default_rng(42))
        plant = PointMass(PointMassConfig.quad_hover(), np.random.default_rng(7))
        logs.append(fly_hover(prim, plant, 1.0, prim.schedule.end))
    assert logs[0].command.tobytes() == logs[1].command.tobytes()
    assert logs[0].altitude.tobytes() == logs[1].altitude.tobytes()


def test_washout_applies_offset_without_noise_then_explores() -> None:
    cfg = hover_config(n_units=20, washout_steps=50, learning_s=5.0, testing_s=1.0)
    prim = SensorimotorPrimitive(cfg, np.random.default_rng(0))
    cmds = [prim.step(np.zeros(3), reward=0.0)[0] for _ in range(50)]
    assert np.all(np.array(cmds) == 0.5)  # W_out = 0, no exploration: the offset alone
    assert prim.phase is LearningPhase.LEARNING
    cmds = [prim.step(np.zeros(3), reward=0.0)[0] for _ in range(50)]
    assert np.std(cmds) > 0.05


def test_save_load_fly_frozen(tmp_path) -> None:
    cfg = hover_config(n_units=100, learning_s=300.0, testing_s=0.0)
    prim = SensorimotorPrimitive(cfg, np.random.default_rng(1))
    fly_hover(prim, PointMass(PointMassConfig.quad_hover(), np.random.default_rng(2)), 1.0,
              prim.schedule.end)  # fmt: skip
    path = prim.save(tmp_path / "hover.npz")
    loaded = SensorimotorPrimitive.load(path, np.random.default_rng(3))
    assert loaded.config == cfg and loaded.frozen
    assert loaded.W_out.tobytes() == prim.W_out.tobytes()
    plant = PointMass(PointMassConfig.quad_hover(), np.random.default_rng(4))
    w_before = loaded.W_out.copy()
    log = fly_hover(loaded, plant, 1.0, 60 * 36)
    assert np.all([ph is LearningPhase.TESTING for ph in log.phase])
    assert np.sqrt(np.mean((log.altitude[-30 * 36 :] - 1.0) ** 2)) < 0.25
    assert np.array_equal(w_before, loaded.W_out)  # frozen: no learning happened


def test_direct_readout_joins_the_params_and_flies_after_load(tmp_path) -> None:
    """enable_direct_readout: the same commands at W_direct = 0; get/set_params then carry
    W_out and W_direct; a wrong length names both shapes; save -> load flies the same."""
    cfg = hover_config(n_units=20, washout_steps=0, learning_s=0.0, testing_s=5.0)
    a = SensorimotorPrimitive(cfg, np.random.default_rng(5))
    b = SensorimotorPrimitive(cfg, np.random.default_rng(5))
    w = np.random.default_rng(6).normal(0.0, 0.01, 20)
    a.set_params(w)
    b.set_params(w)
    b.enable_direct_readout()
    assert b.config.reservoir.direct_readout and b.config.reservoir == b.reservoir.config
    inputs = np.array([1.0, 0.2, -0.5])
    assert a.step(inputs)[0] == b.step(inputs)[0]
    theta = b.get_params()
    assert theta.shape == (24,) and np.array_equal(theta[:20], w) and not theta[20:].any()
    theta[20:] = (-0.01, 0.0, 0.0, 0.02)  # thrust -0.01 per (scaled) p, +0.02 constant
    b.set_params(theta)
    cmd_a, cmd_b = a.step(inputs)[0], b.step(inputs)[0]
    assert abs(cmd_b - cmd_a - (-0.01 * inputs[0] / cfg.input_scales[0] + 0.02)) < 1e-12
    with pytest.raises(ValueError, match=r"24 parameters \(W_out \(1, 20\) \+ W_direct"):
        b.set_params(np.zeros(20))
    loaded = SensorimotorPrimitive.load(b.save(tmp_path / "direct.npz"), np.random.default_rng(7))
    assert np.array_equal(loaded.get_params(), theta)
    assert loaded.config == b.config
