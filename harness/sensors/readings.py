"""Typed sensor readings produced by :mod:`harness.sensors` and consumed by the MAVLink telemetry.

Each reading carries the simulation time at which it was *measured* (``time_s``); a lagged sensor
(GPS) reports an older state at a later publication time. ``None`` in :class:`SensorReadings`
means "no new sample this tick" (sensors run at their own rates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.dynamics.state import fast_constructor


@dataclass(frozen=True, slots=True)
class ImuReading:
    time_s: float
    gyro_frd_radps: np.ndarray  # (3,)
    accel_frd_mps2: np.ndarray  # (3,) specific force, about (0, 0, -9.81) at rest
    temperature_degc: float


@dataclass(frozen=True, slots=True)
class BaroReading:
    time_s: float
    pressure_pa: float
    alt_m: float  # pressure altitude above the start point [m] (noise and drift included)
    temperature_degc: float


@dataclass(frozen=True, slots=True)
class GpsReading:
    time_s: float  # time of the state this fix describes (older than publication by the lag)
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    vel_ned_mps: np.ndarray  # (3,)
    eph_m: float
    epv_m: float
    fix_type: int  # GPS_FIX_TYPE: 3 = 3D
    satellites_visible: int


@dataclass(frozen=True, slots=True)
class RangeReading:
    time_s: float
    distance_m: float  # along the sensor axis (down, tilted with the body)
    min_distance_m: float
    max_distance_m: float
    valid: bool


@dataclass(frozen=True, slots=True)
class SensorReadings:
    imu: ImuReading | None = None
    baro: BaroReading | None = None
    gps: GpsReading | None = None
    rangefinder: RangeReading | None = None


new_imu_reading = fast_constructor(ImuReading)
new_baro_reading = fast_constructor(BaroReading)
new_range_reading = fast_constructor(RangeReading)
new_sensor_readings = fast_constructor(SensorReadings)
