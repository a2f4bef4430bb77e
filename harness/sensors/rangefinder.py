"""Downward rangefinder (lidar/sonar) measuring along the body z axis to a flat ground."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.dynamics.state import VehicleState
from harness.sensors.readings import RangeReading, new_range_reading


@dataclass(slots=True)
class RangefinderConfig:
    """A TFmini-class lidar: 0.1..12 m; invalid beyond range or tilt (beam misses the ground)."""

    min_distance_m: float = 0.05
    max_distance_m: float = 12.0
    noise_std_m: float = 0.005
    mount_offset_down_m: float = 0.0  # sensor below the CG (positive: closer to the ground)
    max_tilt_rad: float = 0.7
    enabled: bool = True


def slant_range_m(agl_m: float, roll_rad: float, pitch_rad: float) -> float:
    """Distance along the body-down axis to a flat ground from height ``agl_m``."""
    cos_tilt = math.cos(roll_rad) * math.cos(pitch_rad)
    return agl_m / cos_tilt if cos_tilt > 1e-3 else float("inf")


class RangefinderModel:
    def __init__(self, config: RangefinderConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng

    def sample(self, state: VehicleState) -> RangeReading | None:
        c = self.config
        if not c.enabled:
            return None
        roll, pitch, _yaw = state.euler_rad.tolist()
        distance = slant_range_m(state.agl_m - c.mount_offset_down_m, roll, pitch)
        if c.noise_std_m > 0.0:
            distance += float(self._rng.normal(0.0, c.noise_std_m))
        tilted = abs(roll) > c.max_tilt_rad or abs(pitch) > c.max_tilt_rad
        valid = (not tilted) and c.min_distance_m <= distance <= c.max_distance_m
        distance = min(max(distance, c.min_distance_m), c.max_distance_m)
        return new_range_reading(state.time_s, distance, c.min_distance_m, c.max_distance_m, valid)
