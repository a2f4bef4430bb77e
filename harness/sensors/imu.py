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
    def __init__(self, config: ImuConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self.gyro_bias_radps = np.zeros(3)
        self.accel_bias_mps2 = np.zeros(3)

    def sample(self, state: VehicleState) -> ImuReading:
        c = self.config
        rng = self._rng
        if c.gyro_bias_walk_std_radps > 0.0:
            self.gyro_bias_radps += rng.normal(0.0, c.gyro_bias_walk_std_radps, 3)
        if c.accel_bias_walk_std_mps2 > 0.0:
            self.accel_bias_mps2 += rng.normal(0.0, c.accel_bias_walk_std_mps2, 3)
        gyro = state.rates_frd_radps + self.gyro_bias_radps
        accel = state.specific_force_frd_mps2 + self.accel_bias_mps2
        if c.gyro_noise_std_radps > 0.0:
            gyro = gyro + rng.normal(0.0, c.gyro_noise_std_radps, 3)
        if c.accel_noise_std_mps2 > 0.0:
            accel = accel + rng.normal(0.0, c.accel_noise_std_mps2, 3)
        return new_imu_reading(state.time_s, gyro, accel, c.temperature_degc)
