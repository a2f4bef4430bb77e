"""Sensor models on states of the real FDM's shape: noise statistics, lag, rates, determinism."""

import dataclasses

import numpy as np
import pytest

from harness.dynamics.state import VehicleState
from harness.sensors import SensorSuite, SensorSuiteConfig
from harness.sensors.baro import isa_pressure_pa
from harness.sensors.rangefinder import slant_range_m


def make_state(t_s: float, down_m: float = -2.0, vn_mps: float = 0.0) -> VehicleState:
    return VehicleState(
        time_s=t_s,
        pos_ned_m=np.array([vn_mps * t_s, 0.0, down_m]),
        vel_ned_mps=np.array([vn_mps, 0.0, 0.0]),
        accel_ned_mps2=np.zeros(3),
        quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
        euler_rad=np.zeros(3),
        rates_frd_radps=np.zeros(3),
        specific_force_frd_mps2=np.array([0.0, 0.0, -9.80665]),
        agl_m=-down_m,
        lat_deg=52.0,
        lon_deg=13.0 + 1e-5 * t_s,
        alt_msl_m=50.0 - down_m,
        motor_cmd_norm=np.zeros(4),
        thrust_n=0.0,
        ground_effect_gain=1.0,
        on_ground=False,
    )


def run(config: SensorSuiteConfig, seed: int, n: int = 500):
    suite = SensorSuite(config, np.random.SeedSequence(seed), origin_alt_msl_m=50.0)
    return [suite.sample(make_state(k / 36.0)) for k in range(n)]


def test_same_seed_same_bits_and_other_seed_differs():
    a, b, c = run(SensorSuiteConfig(), 7), run(SensorSuiteConfig(), 7), run(SensorSuiteConfig(), 8)
    alt = lambda rs: np.array([r.baro.alt_m for r in rs])  # noqa: E731
    assert np.array_equal(alt(a), alt(b))
    assert not np.array_equal(alt(a), alt(c))


def test_baro_noise_std_is_close_to_configured():
    readings = run(SensorSuiteConfig(), 1, n=4000)
    err = np.array([r.baro.alt_m for r in readings]) - 2.0
    detrended = err - np.convolve(err, np.ones(200) / 200, mode="same")
    assert 0.17 < np.std(detrended[200:-200]) < 0.23


def test_noise_free_config_reads_truth():
    readings = run(SensorSuiteConfig.noise_free(), 1, n=50)
    assert all(r.baro.alt_m == pytest.approx(2.0, abs=1e-9) for r in readings)
    assert all(np.allclose(r.imu.accel_frd_mps2, [0, 0, -9.80665]) for r in readings)
    assert readings[0].baro.pressure_pa == pytest.approx(isa_pressure_pa(52.0))


def test_gps_rate_and_lag():
    config = SensorSuiteConfig.noise_free()
    config.gps = dataclasses.replace(config.gps, rate_hz=5.0, lag_s=0.2)
    readings = run(config, 3, n=36 * 4)
    fixes = [(k / 36.0, r.gps) for k, r in enumerate(readings) if r.gps is not None]
    assert 19 <= len(fixes) <= 21  # 5 Hz over 4 s
    for t_pub, fix in fixes[3:]:
        assert t_pub - fix.time_s == pytest.approx(0.2, abs=1.0 / 36 + 1e-9)


def test_run_time_setting_changes_noise_and_rejects_typos():
    suite = SensorSuite(SensorSuiteConfig.noise_free(), np.random.SeedSequence(0), 50.0)
    assert suite.sample(make_state(0.0)).baro.alt_m == pytest.approx(2.0)
    suite.set("baro.noise_std_m", 1.0)
    values = [suite.sample(make_state(k / 36)).baro.alt_m for k in range(200)]
    assert np.std(values) > 0.5
    with pytest.raises(KeyError, match="noise_std_m"):
        suite.set("baro.noise_sdt_m", 1.0)
    with pytest.raises(KeyError, match="unknown sensor"):
        suite.set("sonar.noise_std_m", 1.0)


def test_rangefinder_slant_range_and_validity():
    assert slant_range_m(2.0, 0.0, 0.0) == pytest.approx(2.0)
    assert slant_range_m(2.0, np.radians(60), 0.0) == pytest.approx(4.0)
    readings = run(SensorSuiteConfig.noise_free(), 1, n=2)
    assert readings[0].rangefinder.valid
    assert readings[0].rangefinder.distance_m == pytest.approx(2.0)
