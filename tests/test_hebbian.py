"""Exploratory Hebbian rule: hand-computed sequences, options, and learning hover from W = 0."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.learning.config import HebbianConfig, ScheduleConfig
from controllers.learning.hebbian import ExploratoryHebbian
from controllers.learning.pointmass import PointMass, PointMassConfig, fly_hover
from controllers.learning.primitive import SensorimotorPrimitive, hover_config
from controllers.learning.rewards import hover_reward, sign_pm1
from controllers.learning.schedule import LearningPhase, Schedule


def learner(**kw: object) -> ExploratoryHebbian:
    cfg = HebbianConfig(**{"eta": 0.5, "exploration_sigma": 0.0, **kw})  # type: ignore[arg-type]
    return ExploratoryHebbian(cfg, n_units=2, n_outputs=1, rng=np.random.default_rng(0))


def test_modulator_lowpass_and_update_by_hand() -> None:
    eh = learner(delay_steps=1)
    w = np.zeros((1, 2))
    # step 0: y = 1 -> ybar = 0.2
    eh.explore(np.array([1.0]), np.array([1.0, 0.0]), noise=False)
    assert eh.ybar == pytest.approx([0.2])
    # reward 1 > Pbar 0 -> M = 1; dW = 0.5 * (1 - 0.2) * [1, 0]
    m = eh.learn(1.0, w)
    assert m == pytest.approx([1.0])
    np.testing.assert_allclose(w, [[0.4, 0.0]])
    assert eh.pbar == pytest.approx([0.2])
    # step 1: y = 0 -> ybar = 0.16; reward 0.1 < Pbar 0.2 -> M = 0, no change
    eh.explore(np.array([0.0]), np.array([0.0, 1.0]), noise=False)
    assert eh.ybar == pytest.approx([0.16])
    assert eh.learn(0.1, w) == pytest.approx([0.0])
    np.testing.assert_allclose(w, [[0.4, 0.0]])
    assert eh.pbar == pytest.approx([0.18])
    # step 2: y = 2 -> ybar = 0.528; reward 0.5 > 0.18 -> dW = 0.5 * 1.472 * [1, 1]
    eh.explore(np.array([2.0]), np.array([1.0, 1.0]), noise=False)
    assert eh.learn(0.5, w) == pytest.approx([1.0])
    np.testing.assert_allclose(w, [[0.4 + 0.736, 0.736]])
    assert eh.pbar == pytest.approx([0.244])


def test_delay_uses_state_from_T_steps_back() -> None:
    eh = learner(delay_steps=2)
    w = np.zeros((1, 2))
    eh.explore(np.array([1.0]), np.array([1.0, 0.0]), noise=False)  # t = 0, dy = 0.8
    eh.learn(1.0, w)  # only one step in the buffer: nothing T = 2 back yet
    np.testing.assert_array_equal(w, 0.0)
    assert eh.pbar == pytest.approx([0.2])  # the baseline still tracks
    eh.explore(np.array([0.0]), np.array([0.0, 1.0]), noise=False)  # t = 1
    eh.learn(5.0, w)  # credits t = 0: dW = 0.5 * 0.8 * [1, 0]
    np.testing.assert_allclose(w, [[0.4, 0.0]])


def test_eligibility_window_averages_lags() -> None:
    eh = learner(eligibility_lags=(1, 2))
    w = np.zeros((1, 2))
    eh.explore(np.array([1.0]), np.array([1.0, 0.0]), noise=False)  # dy0 = 0.8
    eh.explore(np.array([0.0]), np.array([0.0, 1.0]), noise=False)  # dy1 = 0 - 0.16
    eh.learn(1.0, w)
    expected = 0.5 * (0.8 * np.array([1.0, 0.0]) + -0.16 * np.array([0.0, 1.0])) / 2
    np.testing.assert_allclose(w[0], expected)


def test_clamped_eta_and_annealing_and_norm_bound() -> None:
    eh = learner()
    w = np.zeros((1, 2))
    eh.explore(np.array([1.0]), np.array([1.0, 0.0]), noise=False)
    eh.learn(1.0, w, eta=0.0)
    np.testing.assert_array_equal(w, 0.0)
    assert eh.pbar == pytest.approx([0.2])

    annealed = learner(anneal_steps=10.0)
    annealed.n_updates = 10
    assert annealed.current_eta() == pytest.approx([0.25])

    bounded = learner(weight_norm_bound=2.0)
    assert bounded.current_eta(w_out=np.array([[1.0, 0.0]])) == pytest.approx([0.25])
    assert bounded.current_eta(w_out=np.array([[3.0, 0.0]])) == pytest.approx([0.0])


def test_sign_follows_rewarded_noise_direction() -> None:
    """If the reward rises with the exploration noise of T steps ago, the readout grows along r
    (with r > 0 constant, y goes up); if it falls with it, the readout goes down."""
    for sign in (1.0, -1.0):
        cfg = HebbianConfig(eta=1e-2, exploration_sigma=0.1, delay_steps=1)
        eh = ExploratoryHebbian(cfg, 3, 1, np.random.default_rng(4))
        w = np.zeros((1, 3))
        r = np.array([1.0, 0.5, 0.2])
        last_nu = 0.0
        for _ in range(2000):
            eh.learn(sign * last_nu, w)
            y = w @ r
            eh.explore(y, r)
            last_nu = float(eh.last_noise[0])
        assert np.sign(w @ r)[0] == sign
        assert abs((w @ r)[0]) > 0.05


def test_noise_statistics_and_determinism() -> None:
    cfg = HebbianConfig(exploration_sigma=0.2, exploration_mu=0.05)
    a = ExploratoryHebbian(cfg, 4, 2, np.random.default_rng(11))
    b = ExploratoryHebbian(cfg, 4, 2, np.random.default_rng(11))
    noise = []
    for _ in range(4000):
        ya = a.explore(np.zeros(2), np.zeros(4))
        yb = b.explore(np.zeros(2), np.zeros(4))
        assert ya.tobytes() == yb.tobytes()
        noise.append(ya)
    n = np.array(noise)
    assert n.mean() == pytest.approx(0.05, abs=0.01)
    assert n.std() == pytest.approx(0.2, rel=0.05)


def test_hover_reward_sign() -> None:
    assert hover_reward(2.0, altitude=0.5, setpoint=1.0) == 2.0  # below, accelerating up: good
    assert hover_reward(2.0, altitude=1.5, setpoint=1.0) == -2.0  # above, accelerating up: bad
    assert hover_reward(-1.0, altitude=1.5, setpoint=1.0) == 1.0
    assert sign_pm1(0.0) == 1.0
    np.testing.assert_array_equal(sign_pm1(np.array([-1.0, 0.0, 2.0])), [-1.0, 1.0, 1.0])


def test_schedule_phases() -> None:
    cfg = hover_config(washout_steps=300, learning_s=10.0, testing_s=5.0)
    sched = Schedule(cfg.schedule, cfg.hebbian)
    assert sched.phase(0) is LearningPhase.WASHOUT and not sched.explore(0) and sched.eta(0) == 0.0
    assert sched.phase(300) is LearningPhase.LEARNING and sched.explore(300) and sched.eta(300) > 0
    assert sched.phase(660) is LearningPhase.TESTING and sched.eta(660) == 0.0
    assert sched.phase(660 + 180) is LearningPhase.DONE


def test_exploration_ramps_down_at_the_end_of_learning() -> None:
    cfg = ScheduleConfig(control_hz=10.0, washout_steps=10, learning_s=1.0, exploration_ramp_s=0.5)
    sched = Schedule(cfg)
    scales = [sched.exploration_scale(k) for k in range(25)]
    assert scales[:10] == [0.0] * 10  # washout
    assert scales[10:16] == [1.0] * 6  # learning, before the ramp's last 5 steps
    assert scales[16:20] == pytest.approx([0.8, 0.6, 0.4, 0.2])
    assert scales[20:] == [0.0] * 5  # testing
    assert all(sched.eta(k) > 0 for k in range(10, 20))  # learning goes on through the ramp
    no_ramp = Schedule(ScheduleConfig(washout_steps=0, learning_s=1.0))
    assert [no_ramp.exploration_scale(k) for k in (0, 35, 36)] == [1.0, 1.0, 0.0]


def test_sigma_scale_scales_the_same_draws() -> None:
    cfg = HebbianConfig(exploration_sigma=0.2)
    for n_outputs in (1, 2):
        a = ExploratoryHebbian(cfg, 4, n_outputs, np.random.default_rng(3))
        b = ExploratoryHebbian(cfg, 4, n_outputs, np.random.default_rng(3))
        for _ in range(20):
            ya = a.explore(np.zeros(n_outputs), np.zeros(4))
            yb = b.explore(np.zeros(n_outputs), np.zeros(4), sigma_scale=0.25)
            np.testing.assert_allclose(yb, 0.25 * ya, rtol=1e-12)


def _hover_run(seed: int, learn: bool) -> float:
    cfg = hover_config(n_units=100, learning_s=400.0 if learn else 0.0, testing_s=60.0)
    prim = SensorimotorPrimitive(cfg, np.random.default_rng(seed))
    plant = PointMass(PointMassConfig.quad_hover(), np.random.default_rng(seed + 1000))
    log = fly_hover(prim, plant, setpoint=1.0, n_steps=prim.schedule.end)
    return log.test_rmse(1.0, last_s=30.0)


@pytest.mark.parametrize("seed", [0, 1])
def test_eh_bootstraps_point_mass_hover_from_zero_weights(seed: int) -> None:
    """W_out = 0, thrust offset 0.5 below hover thrust 0.65: untrained it never leaves the ground
    (RMSE = setpoint = 1 m); after EH learning, frozen, it hovers at the setpoint."""
    untrained = _hover_run(seed, learn=False)
    trained = _hover_run(seed, learn=True)
    assert untrained == pytest.approx(1.0, abs=1e-6)
    assert trained < 0.25


def test_scalar_fast_path_matches_general_path() -> None:
    """Y = 1 uses a float fast path; Y = 2 the vectorised one: same maths, same numbers."""
    cfg = HebbianConfig(eta=0.3, exploration_sigma=0.0, delay_steps=2)
    one = ExploratoryHebbian(cfg, 4, 1, np.random.default_rng(0))
    two = ExploratoryHebbian(cfg, 4, 2, np.random.default_rng(0))
    w1, w2 = np.zeros((1, 4)), np.zeros((2, 4))
    rng = np.random.default_rng(5)
    for _ in range(50):
        reward, y, r = rng.normal(), rng.normal(), rng.normal(size=4)
        m1 = one.learn(reward, w1)
        m2 = two.learn(np.array([reward, reward]), w2)
        np.testing.assert_array_equal(m2, [m1[0], m1[0]])
        one.explore(np.array([y]), r, noise=False)
        two.explore(np.array([y, y]), r, noise=False)
    assert np.any(w1)
    np.testing.assert_allclose(w2, np.vstack([w1, w1]), rtol=1e-12)
    assert one.last_dw_norm >= 0.0


def _vectorised(eh: ExploratoryHebbian) -> ExploratoryHebbian:
    """Force the numpy path of a Y = 1 learner (the reference the float path must equal)."""
    eh._scalar = eh._scalar_learn = False
    return eh


@pytest.mark.parametrize("anneal_steps", [None, 50.0])
@pytest.mark.parametrize("sigma", [0.0, 0.1])
def test_float_path_is_bit_identical_to_vectorised(anneal_steps, sigma) -> None:
    """Y = 1 (hover thrust) runs in python floats; weights, filters, modulator and outputs must
    be the very same bits as the vectorised path's, annealed or not, with exploration noise."""
    cfg = HebbianConfig(eta=0.3, exploration_sigma=sigma, delay_steps=2, anneal_steps=anneal_steps)
    fast = ExploratoryHebbian(cfg, 4, 1, np.random.default_rng(0))
    ref = _vectorised(ExploratoryHebbian(cfg, 4, 1, np.random.default_rng(0)))
    w_fast, w_ref = np.zeros((1, 4)), np.zeros((1, 4))
    rng = np.random.default_rng(5)
    for k in range(200):
        reward, y, r = rng.normal(), rng.normal(), rng.normal(size=4)
        eta = 0.0 if k % 7 == 0 else None
        m_fast, m_ref = fast.learn(reward, w_fast, eta), ref.learn(reward, w_ref, eta)
        np.testing.assert_array_equal(m_fast, m_ref)
        assert fast.last_dw_norm == ref.last_dw_norm
        scale = 0.37 if k % 5 == 0 else 1.0  # the schedule's exploration ramp
        out_fast = fast.explore(np.array([y]), r, noise=k % 3 != 0, sigma_scale=scale)
        out_ref = ref.explore(np.array([y]), r, noise=k % 3 != 0, sigma_scale=scale)
        assert out_fast.tobytes() == out_ref.tobytes()
        assert fast.last_noise.tobytes() == ref.last_noise.tobytes()
    assert np.any(w_fast)
    assert w_fast.tobytes() == w_ref.tobytes()
    assert fast.ybar.tobytes() == ref.ybar.tobytes() and fast.pbar.tobytes() == ref.pbar.tobytes()


def test_primitive_float_path_is_bit_identical() -> None:
    """The hover primitive's float path (offset, clip) against its vectorised path."""
    cfg = hover_config(n_units=20, delay_steps=2, sigma=0.3, washout_steps=5)
    fast = SensorimotorPrimitive(cfg, np.random.default_rng(3))
    ref = SensorimotorPrimitive(cfg, np.random.default_rng(3))
    ref._scalar = False
    _vectorised(ref.learner)
    rng = np.random.default_rng(4)
    for _ in range(300):
        u, reward = rng.normal(size=3) * 3.0, float(rng.normal())
        assert fast.step(u, reward).tobytes() == ref.step(u, reward).tobytes()
    assert fast.W_out.tobytes() == ref.W_out.tobytes()
    assert fast.reservoir.x.tobytes() == ref.reservoir.x.tobytes()
