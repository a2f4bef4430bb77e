"""Reservoir equations, scaling, determinism and persistence."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers.learning.config import ReservoirConfig, to_json
from controllers.learning.reservoir import Reservoir, ReservoirFileError, spectral_radius


def make(seed: int = 0, **kw: object) -> Reservoir:
    return Reservoir(ReservoirConfig(**kw), np.random.default_rng(seed))  # type: ignore[arg-type]


def test_shapes_and_zero_readout() -> None:
    res = make(n_units=37, n_inputs=4, n_outputs=2)
    assert res.W_res.shape == (37, 37)
    assert res.W_in.shape == (37, 4)
    assert res.W_f.shape == (37, 2)
    assert res.W_bias.shape == (37,)
    assert res.W_out.shape == (2, 37)
    assert not res.W_out.any()
    y = res.step(np.ones(4))
    assert y.shape == (2,)
    assert res.r.shape == (37,)
    np.testing.assert_array_equal(y, 0.0)


def test_same_seed_same_bits_different_seed_differs() -> None:
    a, b, c = make(1), make(1), make(2)
    for name in ("W_res", "W_in", "W_f", "W_bias"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.W_res, c.W_res)
    a.W_out[:] = b.W_out[:] = 0.1
    u = np.array([0.3, -0.2, 0.1])
    for _ in range(50):
        ya, yb = a.step(u).copy(), b.step(u).copy()
        assert ya.tobytes() == yb.tobytes()
    assert a.r.tobytes() == b.r.tobytes()


@pytest.mark.parametrize("n", [20, 100])
def test_spectral_normalisation_hits_gain(n: int) -> None:
    for seed in range(5):
        res = make(seed, n_units=n, gain=1.1, scaling="spectral")
        assert res.spectral_radius == pytest.approx(1.1, rel=1e-9)


def test_paper_lambda_scaling() -> None:
    res = make(3, n_units=100, connectivity=0.1, gain=1.1, scaling="paper")
    assert res.lam == pytest.approx(1.1 / np.sqrt(0.1 * 100))
    np.testing.assert_allclose(res.effective_recurrent, res.lam * res.W_res)
    # circular law: rho(W_res) ~ sqrt(pN), so the paper's lambda gives rho ~ g at N = 100
    assert 0.7 < res.spectral_radius < 1.5


def test_sparsity_matches_connectivity() -> None:
    res = make(0, n_units=200, connectivity=0.1)
    density = np.count_nonzero(res.W_res) / res.W_res.size
    assert 0.09 < density < 0.11


def test_leak_dynamics_match_equations() -> None:
    """One step by hand: x1 = (1-tau) x0 + tau (lam W r0 + W_in u + W_f z + b); r1 = tanh(x1)."""
    res = make(4, n_units=30, n_inputs=2, n_outputs=1, tau=0.2, state_noise=0.0)
    rng = np.random.default_rng(9)
    res.x[:] = rng.normal(size=30)
    res.r[:] = np.tanh(res.x)
    res.W_out[:] = rng.normal(size=(1, 30))
    z = np.array([0.7])
    res.set_feedback(z)
    u = np.array([0.5, -1.0])
    x0, r0 = res.x.copy(), res.r.copy()
    y = res.step(u).copy()
    dx = res.lam * res.W_res @ r0 + res.W_in @ u + res.W_f @ z + res.W_bias
    x1 = 0.8 * x0 + 0.2 * dx
    np.testing.assert_allclose(res.x, x1, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(res.r, np.tanh(x1), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(y, res.W_out @ np.tanh(x1), rtol=1e-12)
    # the clean readout is what is fed back next, unless overridden
    np.testing.assert_array_equal(res.z_fb, y)


def test_state_noise_is_uniform_with_configured_amplitude() -> None:
    res = make(5, n_units=100, state_noise=0.1, gain=0.0, bias_scale=0.0, input_scale=0.0)
    deviations = []
    for _ in range(200):
        res.step(np.zeros(3))
        deviations.append(res.r - np.tanh(res.x))
    d = np.concatenate(deviations)
    assert d.min() >= -0.1 and d.max() <= 0.1
    assert d.min() < -0.099 and d.max() > 0.099
    assert abs(d.mean()) < 0.005


def test_leak_relaxes_to_input_drive_fixed_point() -> None:
    """With no recurrence and no noise, x converges geometrically (rate 1 - tau) to W_in u + b."""
    res = make(6, n_units=10, n_inputs=1, gain=0.0, state_noise=0.0, tau=0.1)
    u = np.array([0.4])
    target = res.W_in @ u + res.W_bias
    for _ in range(200):
        res.step(u)
    np.testing.assert_allclose(res.x, target, atol=1e-8)
    res.reset_state()
    res.step(u)
    np.testing.assert_allclose(res.x, 0.1 * target, atol=1e-12)


def test_save_load_round_trip_bit_exact(tmp_path) -> None:
    res = make(7, n_units=20, n_inputs=3, n_outputs=2, state_noise=0.05)
    res.W_out[:] = np.random.default_rng(1).normal(size=res.W_out.shape)
    for _ in range(10):
        res.step(np.array([0.1, 0.2, 0.3]))
    path = res.save(tmp_path / "prim.npz")
    loaded = Reservoir.load(path, np.random.default_rng(123))
    assert loaded.config == res.config
    for name in ("W_res", "W_in", "W_f", "W_bias", "W_out", "x", "r", "z_fb"):
        assert getattr(loaded, name).tobytes() == getattr(res, name).tobytes(), name
    assert loaded.lam == res.lam
    # same weights + same noise stream -> same trajectory
    res.rng = np.random.default_rng(5)
    loaded.rng = np.random.default_rng(5)
    for _ in range(20):
        u = np.array([0.3, -0.1, 0.0])
        assert res.step(u).tobytes() == loaded.step(u).tobytes()


def test_direct_readout_adds_w_direct_on_scaled_inputs_and_one(tmp_path) -> None:
    """y = W_out r + W_direct [u * scale; 1]; off by default, and switching it on with
    W_direct = 0 changes nothing; the weights survive save/load, a file without them is
    rejected."""
    kw = dict(n_units=12, n_inputs=3, n_outputs=2, state_noise=0.0)
    plain, direct = make(3, **kw), make(3, **kw)
    rng = np.random.default_rng(2)
    w_out = rng.normal(size=(2, 12))
    plain.W_out[:] = direct.W_out[:] = w_out
    direct.W_direct[:] = rng.normal(size=(2, 4))  # ignored until switched on
    u, scale = np.array([0.3, -0.2, 0.5]), np.array([1 / 3, 1.0, 1 / 5])
    assert plain.step(u, scale).tobytes() == direct.step(u, scale).tobytes()
    direct.enable_direct_readout()
    assert direct.config.direct_readout and not plain.config.direct_readout
    y_plain, y_direct = plain.step(u, scale).copy(), direct.step(u, scale).copy()
    np.testing.assert_array_equal(plain.r, direct.r)  # the reservoir itself is untouched
    expected = w_out @ direct.r + direct.W_direct @ np.append(u * scale, 1.0)
    np.testing.assert_allclose(y_direct, expected, rtol=1e-12)
    assert not np.allclose(y_direct, y_plain)

    path = direct.save(tmp_path / "direct.npz")
    loaded = Reservoir.load(path, np.random.default_rng(0))
    assert loaded.config.direct_readout
    assert loaded.W_direct.tobytes() == direct.W_direct.tobytes()
    with np.load(path) as d:
        arrays = {k: d[k] for k in d.files if k != "W_direct"}
    _write(tmp_path / "no_direct.npz", **arrays)
    with pytest.raises(ReservoirFileError, match="W_direct is missing"):
        Reservoir.load(tmp_path / "no_direct.npz", np.random.default_rng())
    _write(tmp_path / "bad_direct.npz", **arrays, W_direct=np.zeros((2, 3)))
    with pytest.raises(ReservoirFileError, match=r"W_direct has shape \(2, 3\)"):
        Reservoir.load(tmp_path / "bad_direct.npz", np.random.default_rng())
    # a plain file has no W_direct array and loads with zeros
    plain_path = plain.save(tmp_path / "plain.npz")
    with np.load(plain_path) as d:
        assert "W_direct" not in d.files
    assert not Reservoir.load(plain_path, np.random.default_rng()).W_direct.any()


def test_save_keeps_suffix(tmp_path) -> None:
    path = make(0, n_units=5).save(tmp_path / "weights.smp")
    assert path.exists() and path.name == "weights.smp"


def _write(path, **arrays: object) -> None:
    with open(path, "wb") as f:
        np.savez(f, **arrays)  # type: ignore[arg-type]


def test_bad_files_give_clear_errors(tmp_path) -> None:
    with pytest.raises(FileNotFoundError):
        Reservoir.load(tmp_path / "nope.npz", np.random.default_rng())
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    with pytest.raises(ReservoirFileError, match="not a readable"):
        Reservoir.load(junk, np.random.default_rng())

    res = make(0, n_units=8)
    good = tmp_path / "good.npz"
    res.save(good)
    with np.load(good) as d:
        arrays = {k: d[k] for k in d.files}

    missing = dict(arrays)
    del missing["W_out"]
    _write(tmp_path / "missing.npz", **missing)
    with pytest.raises(ReservoirFileError, match=r"missing array.*W_out"):
        Reservoir.load(tmp_path / "missing.npz", np.random.default_rng())

    wrong = dict(arrays, W_out=np.zeros((1, 9)))
    _write(tmp_path / "wrong.npz", **wrong)
    with pytest.raises(ReservoirFileError, match=r"W_out has shape \(1, 9\)"):
        Reservoir.load(tmp_path / "wrong.npz", np.random.default_rng())

    cfg = dataclasses.replace(res.config, n_units=9)
    mismatch = dict(arrays, config_json=np.array(to_json(cfg)))
    _write(tmp_path / "mismatch.npz", **mismatch)
    with pytest.raises(ReservoirFileError, match="W_res has shape"):
        Reservoir.load(tmp_path / "mismatch.npz", np.random.default_rng())

    badcfg = dict(arrays, config_json=np.array('{"n_units": 8, "frobnicate": 1}'))
    _write(tmp_path / "badcfg.npz", **badcfg)
    with pytest.raises(ReservoirFileError, match="unknown field"):
        Reservoir.load(tmp_path / "badcfg.npz", np.random.default_rng())

    version = dict(arrays, format_version=np.array(99))
    _write(tmp_path / "version.npz", **version)
    with pytest.raises(ReservoirFileError, match="format version 99"):
        Reservoir.load(tmp_path / "version.npz", np.random.default_rng())

    nan = dict(arrays, W_in=np.full_like(arrays["W_in"], np.nan))
    _write(tmp_path / "nan.npz", **nan)
    with pytest.raises(ReservoirFileError, match="non-finite"):
        Reservoir.load(tmp_path / "nan.npz", np.random.default_rng())


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="connectivity"):
        ReservoirConfig(connectivity=0.0)
    with pytest.raises(ValueError, match="scaling"):
        ReservoirConfig(scaling="magic")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="tau"):
        ReservoirConfig(tau=1.5)


def test_small_nilpotent_draw_is_redrawn() -> None:
    """N = 3, p = 0.1: most draws are nilpotent; spectral scaling must still reach g."""
    for seed in range(10):
        res = make(seed, n_units=3, connectivity=0.1, n_inputs=1)
        assert spectral_radius(res.effective_recurrent) == pytest.approx(1.1)
