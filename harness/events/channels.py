"""Measurement channels the controller sees, and how to read/write one scalar of each.

A channel names one scalar of what the vehicle publishes: a field of the autopilot's estimate
(ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT) or of a raw sensor reading (ALTITUDE and the
baro fields of HIGHRES_IMU, DISTANCE_SENSOR, GPS_RAW_INT, HIGHRES_IMU). A *group* (``alt``,
``north``, ``east``) is a primary estimate channel whose perturbation (output - input) is added to
the matching sensor channels too, so every altitude source the controller may use agrees (``fly
pid`` holds DISTANCE_SENSOR height when it is valid and LOCAL_POSITION_NED otherwise). Each member
of a group gets its own instance of the fault (own noise draws, own frozen value, own delay line);
absolute values (``stuck`` value, ``clamp`` range) mean the same for every member: height above
the start point (the rangefinder measures above the ground, which is the start point).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from harness.dynamics.frames import EARTH_RADIUS_M, euler_to_quat
from harness.dynamics.state import VehicleState
from harness.scenario.schema import CHANNEL_NAMES as SCHEMA_CHANNEL_NAMES

PA_PER_M = 12.0  # ISA pressure lapse near sea level [Pa/m], keeps baro pressure consistent


@dataclass(frozen=True)
class Channel:
    name: str
    source: str  # "estimate" | "baro" | "rangefinder" | "gps" | "imu"
    get: Callable[[object], float]
    set: Callable[[object, float], object]


def _vec_replace(obj, attr: str, i: int, value: float):
    arr = np.array(getattr(obj, attr), dtype=float)
    arr[i] = value
    return dataclasses.replace(obj, **{attr: arr})


# ---- estimate (VehicleState) -------------------------------------------------------------


def _est_alt_get(s: VehicleState) -> float:
    return -float(s.pos_ned_m[2])


def _est_alt_set(s: VehicleState, v: float) -> VehicleState:
    d = v - _est_alt_get(s)
    pos = np.array(s.pos_ned_m, dtype=float)
    pos[2] = -v
    return dataclasses.replace(s, pos_ned_m=pos, agl_m=s.agl_m + d, alt_msl_m=s.alt_msl_m + d)


def _est_horiz(i: int):
    def get(s: VehicleState) -> float:
        return float(s.pos_ned_m[i])

    def set_(s: VehicleState, v: float) -> VehicleState:
        d = v - float(s.pos_ned_m[i])
        pos = np.array(s.pos_ned_m, dtype=float)
        pos[i] = v
        if i == 0:
            return dataclasses.replace(
                s, pos_ned_m=pos, lat_deg=s.lat_deg + math.degrees(d / EARTH_RADIUS_M)
            )
        coslat = max(math.cos(math.radians(s.lat_deg)), 1e-6)
        return dataclasses.replace(
            s, pos_ned_m=pos, lon_deg=s.lon_deg + math.degrees(d / (EARTH_RADIUS_M * coslat))
        )

    return get, set_


def _est_vel(i: int):
    return (
        lambda s: float(s.vel_ned_mps[i]),
        lambda s, v: _vec_replace(s, "vel_ned_mps", i, v),
    )


def _est_euler(i: int):
    def set_(s: VehicleState, v: float) -> VehicleState:
        e = np.array(s.euler_rad, dtype=float)
        e[i] = v
        return dataclasses.replace(s, euler_rad=e, quat_wxyz=euler_to_quat(*e))

    return (lambda s: float(s.euler_rad[i])), set_


# ---- raw sensors ---------------------------------------------------------------------------


def _baro_set(b, v: float):
    return dataclasses.replace(b, alt_m=v, pressure_pa=b.pressure_pa - (v - b.alt_m) * PA_PER_M)


def _gps_north_set(g, v: float):
    return dataclasses.replace(g, lat_deg=math.degrees(v / EARTH_RADIUS_M))


def _gps_east_set(g, v: float):
    coslat = max(math.cos(math.radians(g.lat_deg)), 1e-6)
    return dataclasses.replace(g, lon_deg=math.degrees(v / (EARTH_RADIUS_M * coslat)))


def _gps_north_get(g) -> float:
    return math.radians(g.lat_deg) * EARTH_RADIUS_M


def _gps_east_get(g) -> float:
    coslat = max(math.cos(math.radians(g.lat_deg)), 1e-6)
    return math.radians(g.lon_deg) * EARTH_RADIUS_M * coslat


def _vec_accessors(attr: str, i: int):
    return (lambda m: float(getattr(m, attr)[i])), (lambda m, v: _vec_replace(m, attr, i, v))


def _build() -> dict[str, Channel]:
    ch: dict[str, Channel] = {}

    def add(name: str, source: str, get, set_) -> None:
        ch[name] = Channel(name, source, get, set_)

    add("estimate.alt", "estimate", _est_alt_get, _est_alt_set)
    for i, axis in enumerate(("north", "east")):
        add(f"estimate.{axis}", "estimate", *_est_horiz(i))
    for i, axis in enumerate(("vn", "ve", "vd")):
        add(f"estimate.{axis}", "estimate", *_est_vel(i))
    for i, axis in enumerate(("roll", "pitch", "yaw")):
        add(f"estimate.{axis}", "estimate", *_est_euler(i))
    add("baro.alt", "baro", lambda b: b.alt_m, _baro_set)
    add(
        "rangefinder.distance",
        "rangefinder",
        lambda r: r.distance_m,
        lambda r, v: dataclasses.replace(
            r, distance_m=v, valid=r.valid and r.min_distance_m <= v <= r.max_distance_m
        ),
    )
    add("gps.north", "gps", _gps_north_get, _gps_north_set)
    add("gps.east", "gps", _gps_east_get, _gps_east_set)
    add(
        "gps.alt",
        "gps",
        lambda g: g.alt_msl_m,
        lambda g, v: dataclasses.replace(g, alt_msl_m=v),
    )
    for i, axis in enumerate(("vn", "ve", "vd")):
        add(f"gps.{axis}", "gps", *_vec_accessors("vel_ned_mps", i))
    for kind, attr in (("accel", "accel_frd_mps2"), ("gyro", "gyro_frd_radps")):
        for i, axis in enumerate("xyz"):
            add(f"imu.{kind}_{axis}", "imu", *_vec_accessors(attr, i))
    return ch


CHANNELS: dict[str, Channel] = _build()

#: groups: primary estimate channel -> sensor channels that get the same kind of fault
GROUPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "alt": ("estimate.alt", ("baro.alt", "rangefinder.distance")),
    "north": ("estimate.north", ("gps.north",)),
    "east": ("estimate.east", ("gps.east",)),
}

CHANNEL_NAMES: tuple[str, ...] = (*GROUPS, *CHANNELS)
assert CHANNEL_NAMES == SCHEMA_CHANNEL_NAMES, "harness/scenario/schema.py CHANNEL_NAMES is stale"

#: sensor units of MAV_CMD_INJECT_FAILURE -> channels they act on
SENSOR_SOURCES = ("baro", "rangefinder", "gps", "imu")


def channels_of_source(source: str) -> list[str]:
    return [n for n, c in CHANNELS.items() if c.source == source]
