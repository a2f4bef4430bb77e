"""Typed values that cross the FDM boundary.

Everything here is SI, positions and velocities in the local NED frame whose origin is the start
point on the ground, body quantities in FRD. Conversions from JSBSim's imperial units and frames
happen only in :mod:`harness.dynamics.fdm`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np


class YawMode(IntEnum):
    """How the inner loop interprets the yaw channel of :class:`InnerLoopCommand`."""

    ANGLE = 0  # hold ``yaw_rad``
    RATE = 1  # track ``yaw_rate_radps``


class AttitudeMode(IntEnum):
    """How the inner loop interprets roll/pitch of :class:`InnerLoopCommand`."""

    ANGLE = 0  # track ``roll_rad`` / ``pitch_rad`` (the paper's attitude-stabilised controller)
    BODY_RATE = 1  # track ``roll_rate_radps`` / ``pitch_rate_radps`` directly


@dataclass(frozen=True, slots=True)
class InnerLoopCommand:
    """The input u = (roll, pitch, yaw, thrust) of the attitude-stabilised inner loop.

    ``thrust_norm`` is the raw collective command in [0, 1], *including* the dead band: below the
    aircraft's dead band the props idle (see ``aircraft/README.md`` for the numbers).
    """

    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    yaw_rate_radps: float = 0.0
    thrust_norm: float = 0.0
    yaw_mode: YawMode = YawMode.RATE
    attitude_mode: AttitudeMode = AttitudeMode.ANGLE
    roll_rate_radps: float = 0.0
    pitch_rate_radps: float = 0.0


IDLE_COMMAND = InnerLoopCommand()


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Ground-truth state of the simulated vehicle at ``time_s``.

    Fields (units, frame, shape):

    - ``time_s``: simulation time since start [s], scalar.
    - ``pos_ned_m``: position of the CG relative to the start point, NED [m], (3,).
    - ``vel_ned_mps``: velocity, NED [m/s], (3,).
    - ``accel_ned_mps2``: kinematic acceleration, NED [m/s^2], (3,) (no gravity: 0 at rest).
    - ``quat_wxyz``: attitude, rotation body FRD -> NED, scalar first, (4,).
    - ``euler_rad``: roll, pitch, yaw (ZYX Tait-Bryan) [rad], (3,).
    - ``rates_frd_radps``: body angular rates p, q, r [rad/s], (3,).
    - ``specific_force_frd_mps2``: what an ideal accelerometer at the CG measures, FRD
      [m/s^2], (3,) (about (0, 0, -9.81) at rest).
    - ``agl_m``: height of the CG above ground level [m].
    - ``lat_deg``, ``lon_deg``, ``alt_msl_m``: geodetic position (WGS-84) [deg, deg, m].
    - ``motor_cmd_norm``: per-motor command after mixer and lag, order FR, AL, FL, AR, (4,).
    - ``thrust_n``: total rotor thrust including ground effect [N].
    - ``ground_effect_gain``: T_IGE / T_OGE applied this step [-].
    - ``on_ground``: any contact point is touching the ground.
    """

    time_s: float
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray
    accel_ned_mps2: np.ndarray
    quat_wxyz: np.ndarray
    euler_rad: np.ndarray
    rates_frd_radps: np.ndarray
    specific_force_frd_mps2: np.ndarray
    agl_m: float
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    motor_cmd_norm: np.ndarray
    thrust_n: float
    ground_effect_gain: float
    on_ground: bool
    extra: dict = field(default_factory=dict)


def _slot_setters(cls) -> tuple[list[str], list] | None:
    """Field names and slot setters of a slotted dataclass without __post_init__, else None."""
    names = [f.name for f in dataclasses.fields(cls)]
    descriptors = [cls.__dict__.get(n) for n in names]
    if hasattr(cls, "__post_init__") or not all(
        type(d).__name__ == "member_descriptor" for d in descriptors
    ):
        return None
    return names, [d.__set__ for d in descriptors]


def _generate(cls, setters: list, name: str, lines: list[str], **extra):
    namespace = {"_new": object.__new__, "_cls": cls, **extra}
    namespace.update({f"_set{i}": setter for i, setter in enumerate(setters)})
    exec("\n".join(lines), namespace)  # generated from the dataclass' own fields
    return namespace[name]


def fast_constructor(cls):
    """A positional constructor for a frozen, slotted dataclass, ~2x faster than its __init__.

    A frozen dataclass' generated __init__ goes through ``object.__setattr__`` per field; this
    writes the slots through their member descriptors (all fields positional, no defaults
    applied), giving the identical object. Falls back to ``cls`` itself for other layouts.
    """
    layout = _slot_setters(cls)
    if layout is None:
        return cls
    names, setters = layout
    lines = [f"def build({', '.join(names)}):", "    obj = _new(_cls)"]
    lines += [f"    _set{i}(obj, {name})" for i, name in enumerate(names)]
    lines.append("    return obj")
    build = _generate(cls, setters, "build", lines)
    build.__doc__ = f"Positional fast constructor of {cls.__name__}."
    return build


def fast_replacer(cls):
    """``dataclasses.replace`` for a frozen, slotted dataclass, ~4x faster (keyword changes only).

    Same trick as :func:`fast_constructor`: the copy's slots are written through their member
    descriptors, unchanged fields taken from ``obj`` (the same objects ``replace`` passes on).
    Falls back to ``dataclasses.replace`` for other layouts.
    """
    layout = _slot_setters(cls)
    if layout is None:
        return dataclasses.replace
    names, setters = layout
    keep = ", ".join(f"{n}=_KEEP" for n in names)
    lines = [f"def replace(obj, *, {keep}):", "    new = _new(_cls)"]
    lines += [
        f"    _set{i}(new, obj.{name} if {name} is _KEEP else {name})"
        for i, name in enumerate(names)
    ]
    lines.append("    return new")
    replace = _generate(cls, setters, "replace", lines, _KEEP=object())
    replace.__doc__ = f"dataclasses.replace for {cls.__name__}, keyword changes only."
    return replace


#: ``dataclasses.replace(state, ...)`` for the per-tick estimate
replace_state = fast_replacer(VehicleState)
