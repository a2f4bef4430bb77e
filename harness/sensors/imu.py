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
    -0.0 into 0.0, which no later addition can tell apart), at ~40 % of the cost.
    """

    def __init__(self, config: ImuConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self.gyro_bias_radps = np.zeros(3)
        self.accel_bias_mps2 = np.zeros(3)
        self._scales_for: tuple[float, ...] = ()
        self._scales = np.zeros(0)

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
        d = self._rng.standard_normal(scales.size) * scales if scales.size else scales
        k = 0
        if gyro_walk > 0.0:
            self.gyro_bias_radps += d[k : k + 3]
            k += 3
        if accel_walk > 0.0:
            self.accel_bias_mps2 += d[k : k + 3]
            k += 3
        gyro = state.rates_frd_radps + self.gyro_bias_radps
        accel = state.specific_force_frd_mps2 + self.accel_bias_mps2
        if gyro_noise > 0.0:
            gyro = gyro + d[k : k + 3]
            k += 3
        if accel_noise > 0.0:
            accel = accel + d[k : k + 3]
        return new_imu_reading(state.time_s, gyro, accel, c.temperature_degc)
