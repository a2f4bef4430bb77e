"""SmpPolicy (``fly smp``) drives the point mass through the Policy interface."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from controllers.learning.pointmass import PointMass, PointMassConfig
from controllers.policies.base import Policy
from controllers.policies.smp import SmpConfig, SmpPolicy


def _estimate(p: float, v: float, a: float) -> SimpleNamespace:
    """The fields of controllers.link.estimate.Estimate that the policy reads (NED)."""
    return SimpleNamespace(
        agl_m=p, pos_ned_m=np.array([0.0, 0.0, -p]), vel_ned_mps=np.array([0.0, 0.0, -v]),
        accel_ned_mps2=np.array([0.0, 0.0, -a]), euler_rad=np.zeros(3),
    )  # fmt: skip


#: hover_config's point-mass tuning (the JSBSim defaults of SmpConfig are for ~45 m/s^2 per unit)
POINT_MASS_CFG = SmpConfig(
    alt_sp_m=1.0, delay_steps=None, learning_s=300.0, seed=3, thrust_offset=0.5,
    bump_base_delta=0.1, eta=2e-4, sigma=None, input_scales=None, tau=0.05,
    exploration_ramp_s=0.0, eligibility_window=1,
)  # fmt: skip


def _fly_point_mass(policy: SmpPolicy, steps: int) -> tuple[np.ndarray, np.ndarray, set]:
    """Fly ``policy`` on the quad-hover point mass (plant seed 0) from rest for ``steps``
    control steps; returns the altitude and the smp_phase of each step and the set of signal
    name sets the policy reported."""
    plant = PointMass(PointMassConfig.quad_hover(), np.random.default_rng(0))
    p = v = a = 0.0
    policy.reset(_estimate(p, v, a))
    alts, phases, names = [], [], set()
    for k in range(steps):
        att, signals = policy.step(_estimate(p, v, a), k / 36.0)
        names.add(frozenset(signals))
        ps, vs, as_ = plant.step(att.thrust_norm)
        p, v, a = float(ps[0]), float(vs[0]), float(as_[0])
        alts.append(p)
        phases.append(signals["smp_phase"])
    return np.array(alts), np.array(phases), names


def test_smp_policy_estimates_delay_learns_and_saves(tmp_path) -> None:
    save = tmp_path / "hover.npz"
    cfg = POINT_MASS_CFG.__class__(**{**POINT_MASS_CFG.__dict__, "save_path": str(save)})
    policy = SmpPolicy(cfg)
    assert isinstance(policy, Policy)
    alts, phases, names = _fly_point_mass(policy, cfg.bump_steps + 1 + 300 + 300 * 36 + 40 * 36)
    assert names == {frozenset(policy.signal_names)}
    assert policy.delay is not None and policy.delay.lag == 2
    test = alts[phases == 2.0]
    assert len(test) > 30 * 36
    assert np.sqrt(np.mean((test - 1.0) ** 2)) < 0.25
    policy.close()
    assert save.exists()

    frozen = SmpPolicy(SmpConfig(alt_sp_m=1.0, load_path=str(save)))
    assert frozen.primitive is not None and frozen.primitive.frozen
    np.testing.assert_array_equal(frozen.primitive.W_out, policy.primitive.W_out)
    # --direct-readout cannot change a saved primitive: a clear error, not a silent no-op
    import pytest

    with pytest.raises(ValueError, match=r"--direct-readout: .*hover.npz has no direct readout"):
        SmpPolicy(SmpConfig(alt_sp_m=1.0, load_path=str(save), direct_readout=True))


def test_bump_repeats_while_the_delay_is_not_significant() -> None:
    """A vehicle that does not respond (here: acceleration unrelated to thrust) gets further bump
    rounds up to ``bump_rounds_max``; the learning phase is shortened by as much, so the test
    still starts on time."""
    cfg = SmpConfig(delay_steps=None, bump_steps=60, bump_rounds_max=3, learning_s=100.0, seed=1)
    policy = SmpPolicy(cfg)
    rng = np.random.default_rng(9)
    policy.reset(_estimate(0.0, 0.0, 0.0))
    phases = []
    for k in range(3 * 60 + 2):
        _, signals = policy.step(_estimate(0.0, 0.0, float(rng.normal())), k / 36.0)
        phases.append(signals["smp_phase"])
    assert phases[: 3 * 60] == [-1.0] * (3 * 60)  # three rounds of bumping, then washout
    assert phases[-1] == 0.0
    assert policy.delay is not None and policy.delay.n_samples == 3 * 60
    learning_s = policy.primitive.config.schedule.learning_s
    assert learning_s == 100.0 - 2 * 60 / 36.0


def _fly_smp_args(*extra: str):
    import argparse

    from controllers.policies.smp import add_arguments

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(["--units", "20", *extra])


def test_fly_smp_reservoir_flags_reach_both_reservoirs_and_the_saved_file(tmp_path) -> None:
    from controllers.policies.smp import build

    args = _fly_smp_args(
        "--state-noise", "0.03", "--scaling", "paper", "--gain", "0.9", "--bias-scale", "0.7",
        "--input-weight-scale", "0.5", "--feedback-scale", "0.02", "--connectivity", "0.2",
        "--lateral", "smp", "--delay", "1", "--save", str(tmp_path / "p.npz"),
    )  # fmt: skip
    policy = build(args)
    hover = policy.primitive.reservoir.config
    expected = {
        "state_noise": 0.03, "scaling": "paper", "gain": 0.9, "bias_scale": 0.7,
        "input_scale": 0.5, "feedback_scale": 0.02, "connectivity": 0.2,
    }  # fmt: skip
    assert {k: getattr(hover, k) for k in expected} == expected
    lateral = policy.lateral_primitive.reservoir.config
    assert {k: getattr(lateral, k) for k in expected} == expected
    # the paper's scaling: lambda = g / sqrt(pN), not g / measured radius
    assert policy.primitive.reservoir.lam == 0.9 / np.sqrt(0.2 * 20)
    policy.close()  # --save: the file carries the configuration, so --load flies the same
    loaded = SmpPolicy(SmpConfig(load_path=str(tmp_path / "p.npz")))
    assert loaded.primitive.reservoir.config == hover


def test_fly_smp_rejects_a_bad_reservoir_value_before_flying() -> None:
    import pytest

    from controllers.policies.smp import build

    with pytest.raises(SystemExit, match="state_noise must be >= 0"):
        build(_fly_smp_args("--state-noise", "-0.1"))
    with pytest.raises(SystemExit, match="connectivity must be in"):
        build(_fly_smp_args("--connectivity", "0"))


def test_fly_smp_weight_norm_bound_reaches_the_learner_and_holds_the_readout() -> None:
    """--weight-norm-bound: the hover learner gets it, and on the point mass the learned readout
    stops near the bound while the unbounded one grows past it."""
    import pytest

    from controllers.policies.smp import build

    policy = build(_fly_smp_args("--weight-norm-bound", "0.03", "--delay", "1"))
    assert policy.primitive.config.hebbian.weight_norm_bound == 0.03
    with pytest.raises(SystemExit, match="weight_norm_bound must be > 0"):
        build(_fly_smp_args("--weight-norm-bound", "0"))

    def learned_norm(bound: float | None) -> float:
        cfg = SmpConfig(**{**POINT_MASS_CFG.__dict__, "weight_norm_bound": bound})
        policy = SmpPolicy(cfg)
        _fly_point_mass(policy, cfg.bump_steps + 1 + 300 + 120 * 36)
        return float(np.linalg.norm(policy.primitive.W_out))

    free = learned_norm(None)
    bound = 0.5 * free
    held = learned_norm(bound)
    assert held <= bound * 1.01 < free


def test_fly_smp_direct_readout_lets_eh_learn_the_input_weights(tmp_path) -> None:
    """--direct-readout: the hover readout reads [r; u; 1] and EH learns W_direct with W_out
    (from zero); the point mass still learns to hover, and the saved primitive keeps both."""
    from controllers.policies.smp import build

    policy = build(_fly_smp_args("--direct-readout", "--delay", "1"))
    assert policy.primitive.config.reservoir.direct_readout
    assert not build(_fly_smp_args("--delay", "1")).primitive.config.reservoir.direct_readout

    save = tmp_path / "direct.npz"
    cfg = SmpConfig(**{**POINT_MASS_CFG.__dict__, "direct_readout": True, "save_path": str(save)})
    policy = SmpPolicy(cfg)
    alts, phases, _ = _fly_point_mass(policy, cfg.bump_steps + 1 + 300 + 300 * 36 + 40 * 36)
    prim = policy.primitive
    assert np.any(prim.reservoir.W_direct != 0.0) and np.any(prim.W_out != 0.0)
    test = alts[phases == 2.0]
    assert np.sqrt(np.mean((test - 1.0) ** 2)) < 0.25
    policy.close()
    loaded = SmpPolicy(SmpConfig(alt_sp_m=1.0, load_path=str(save))).primitive
    assert np.array_equal(loaded.get_params(), prim.get_params())
