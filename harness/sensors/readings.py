"""Typed sensor readings produced by :mod:`harness.sensors` and consumed by the MAVLink telemetry.

Each reading carries the simulation time at which it was *measured* (``time_s``); a lagged sensor
(GPS) reports an older state at a later publication time. ``None`` in :class:`SensorReadings`
means "no new sample this tick" (sensors run at their own rates).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np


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


def fast_constructor(cls):
    """A positional constructor for a frozen, slotted dataclass, ~2x faster than its __init__.

    A frozen dataclass' generated __init__ goes through ``object.__setattr__`` per field; this
    writes the slots through their member descriptors (all fields positional, no defaults
    applied), giving the identical object. Falls back to ``cls`` itself for other layouts.
    """
    names = [f.name for f in dataclasses.fields(cls)]
    descriptors = [cls.__dict__.get(n) for n in names]
    if hasattr(cls, "__post_init__") or not all(
        type(d).__name__ == "member_descriptor" for d in descriptors
    ):
        return cls
    lines = [f"def build({', '.join(names)}):", "    obj = _new(_cls)"]
    lines += [f"    _set{i}(obj, {name})" for i, name in enumerate(names)]
    lines.append("    return obj")
    namespace = {"_new": object.__new__, "_cls": cls}
    namespace.update({f"_set{i}": d.__set__ for i, d in enumerate(descriptors)})
    exec("\n".join(lines), namespace)  # generated from the dataclass' own fields
    build = namespace["build"]
    build.__doc__ = f"Positional fast constructor of {cls.__name__}."
    return build


new_imu_reading = fast_constructor(ImuReading)
new_baro_reading = fast_constructor(BaroReading)
new_range_reading = fast_constructor(RangeReading)
new_sensor_readings = fast_constructor(SensorReadings)
