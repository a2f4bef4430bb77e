"""Barometer: pressure altitude with white noise and a slow random-walk drift."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.dynamics.state import VehicleState
from harness.sensors.readings import BaroReading, new_baro_reading

SEA_LEVEL_PRESSURE_PA = 101_325.0
SEA_LEVEL_TEMPERATURE_K = 288.15
LAPSE_RATE_K_PER_M = 0.0065
# g0 * M / (R * L) of the ISA troposphere
_ISA_EXPONENT = 5.255877


def isa_pressure_pa(alt_msl_m: float) -> float:
    """ISA troposphere pressure at a geopotential altitude (good to well below 11 km)."""
    return (
        SEA_LEVEL_PRESSURE_PA
        * (1.0 - LAPSE_RATE_K_PER_M * alt_msl_m / SEA_LEVEL_TEMPERATURE_K) ** _ISA_EXPONENT
    )


@dataclass(slots=True)
class BaroConfig:
    """``noise_std_m`` like ArduPilot's SIM_BARO_RND (0.2 m); drift is a random walk per sample."""

    noise_std_m: float = 0.2
    drift_walk_std_m: float = 0.0005
    temperature_degc: float = 25.0


class BaroModel:
    def __init__(self, config: BaroConfig, rng: np.random.Generator, origin_alt_msl_m: float):
        self.config = config
        self._rng = rng
        self._origin_alt_msl_m = origin_alt_msl_m
        self.drift_m = 0.0

    def sample(self, state: VehicleState) -> BaroReading:
        c = self.config
        walk, noise_std = c.drift_walk_std_m, c.noise_std_m
        noise = 0.0
        if walk > 0.0 and noise_std > 0.0:
            # both draws in one call: normal(0, s) is 0 + s * z of the same stream (the ``0 +``
            # only turns -0.0 into 0.0, which the sums below cannot tell apart)
            z_walk, z_noise = self._rng.standard_normal(2).tolist()
            self.drift_m += walk * z_walk
            noise = noise_std * z_noise
        elif walk > 0.0:
            self.drift_m += float(self._rng.normal(0.0, walk))
        elif noise_std > 0.0:
            noise = float(self._rng.normal(0.0, noise_std))
        alt_m = -float(state.pos_ned_m[2]) + self.drift_m + noise
        pressure = isa_pressure_pa(self._origin_alt_msl_m + alt_m)
        return new_baro_reading(state.time_s, pressure, alt_m, c.temperature_degc)
