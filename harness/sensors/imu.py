"""Inertial measurement unit: gyro and accelerometer with white noise and a random-walk bias."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.dynamics.state import VehicleState
from harness.sensors.readings import ImuReading, new_imu_reading


@dataclass(slots=True)
class ImuConfig:
    """Noise densities are per sample at the IMU's publication rate (the control tick).

    Defaults are of the order of a consumer MEMS IMU (ICM-20602 class) after PX4's filtering,
    and of ArduPilot SITL's ``SIM_ACC_RND`` / ``SIM_GYR_RND``.
    """

    gyro_noise_std_radps: float = 0.002
    gyro_bias_walk_std_radps: float = 1e-5  # per sample
    accel_noise_std_mps2: float = 0.02
    accel_bias_walk_std_mps2: float = 1e-4
    temperature_degc: float = 25.0


class ImuModel:
    """Per sample, in this order of draws: gyro bias walk, accel bias walk, gyro noise, accel
    noise (three each; a term whose std is 0 draws nothing).

    Speed: the draws of a sample come from one ``standard_normal(3 k)`` call for the k terms
    that are on, scaled per element. ``normal(0, s, 3)`` is ``0 + s * z`` per element of the
    same stream, so the values are the ones separate 3-element calls give (``0 +`` only turns a
    -0.0 into 0.0, which no later addition can tell apart), at ~40 % of the cost. The sums are
    then done in plain floats (IEEE additions in the same order as numpy's, so the same bits)
    and the reading's two vectors are views of one array.
    """

    def __init__(self, config: ImuConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._gyro_bias = [0.0, 0.0, 0.0]  # plain floats: 3-element numpy ops cost more
        self._accel_bias = [0.0, 0.0, 0.0]  # in call overhead than they compute
        self._scales_for: tuple[float, ...] = ()
        self._scales = np.zeros(0)

    @property
    def gyro_bias_radps(self) -> np.ndarray:
        """The gyro bias now (a copy; assign to change it)."""
        return np.array(self._gyro_bias)

    @gyro_bias_radps.setter
    def gyro_bias_radps(self, value) -> None:
        self._gyro_bias = [float(v) for v in value]

    @property
    def accel_bias_mps2(self) -> np.ndarray:
        """The accelerometer bias now (a copy; assign to change it)."""
        return np.array(self._accel_bias)

    @accel_bias_mps2.setter
    def accel_bias_mps2(self, value) -> None:
        self._accel_bias = [float(v) for v in value]

    def _batch_scales(self, stds: tuple[float, float, float, float]) -> np.ndarray:
        """Per-element scales of the terms that are on, 3 each (rebuilt when the config
        changed)."""
        if stds != self._scales_for:
            self._scales_for = stds
            self._scales = np.repeat(np.array([s for s in stds if s > 0.0], dtype=float), 3)
        return self._scales

    def sample(self, state: VehicleState) -> ImuReading:
        c = self.config
        gyro_walk, accel_walk = c.gyro_bias_walk_std_radps, c.accel_bias_walk_std_mps2
        gyro_noise, accel_noise = c.gyro_noise_std_radps, c.accel_noise_std_mps2
        scales = self._batch_scales((gyro_walk, accel_walk, gyro_noise, accel_noise))
        d = (self._rng.standard_normal(scales.size) * scales).tolist() if scales.size else []
        k = 0
        gb, ab = self._gyro_bias, self._accel_bias
        if gyro_walk > 0.0:
            gb = self._gyro_bias = [gb[0] + d[0], gb[1] + d[1], gb[2] + d[2]]
            k = 3
        if accel_walk > 0.0:
            ab = self._accel_bias = [ab[0] + d[k], ab[1] + d[k + 1], ab[2] + d[k + 2]]
            k += 3
        p, q, r = state.rates_frd_radps.tolist()
        fx, fy, fz = state.specific_force_frd_mps2.tolist()
        g0, g1, g2 = p + gb[0], q + gb[1], r + gb[2]
        a0, a1, a2 = fx + ab[0], fy + ab[1], fz + ab[2]
        if gyro_noise > 0.0:
            g0, g1, g2 = g0 + d[k], g1 + d[k + 1], g2 + d[k + 2]
            k += 3
        if accel_noise > 0.0:
            a0, a1, a2 = a0 + d[k], a1 + d[k + 1], a2 + d[k + 2]
        v = np.array((g0, g1, g2, a0, a1, a2))
        return new_imu_reading(state.time_s, v[0:3], v[3:6], c.temperature_degc)
