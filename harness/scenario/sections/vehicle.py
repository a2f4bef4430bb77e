"""The ``[vehicle]`` table: aircraft, clock, rates, noise, autopilot parameters and flavour."""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from harness.scenario.validation import _describe, _Validator

FLAVORS = ("px4", "ardupilot")
CLOCKS = ("lockstep", "realtime")


@dataclass(frozen=True)
class ScenarioVehicle:
    aircraft: str = "smp_quad"
    clock: str = "lockstep"
    speed: float = 1.0
    physics_hz: float = 360.0
    control_hz: float = 36.0
    noise_free: bool = False
    params: Mapping[str, float] = field(default_factory=dict)
    flavor: str = "px4"  # the autopilot dialect the vehicle speaks: "px4" or "ardupilot"


def parse_vehicle(v: _Validator, data: dict[str, Any]) -> ScenarioVehicle:
    veh_raw = v.table(
        data.get("vehicle", {}),
        ("vehicle",),
        (
            "aircraft",
            "clock",
            "speed",
            "physics_hz",
            "control_hz",
            "noise_free",
            "params",
            "flavor",
        ),
    )
    noise_free = veh_raw.get("noise_free", False)
    if not isinstance(noise_free, bool):
        raise v.error(
            ("vehicle", "noise_free"), f"expected true or false, got {_describe(noise_free)}"
        )
    vparams: dict[str, float] = {}
    raw_params = veh_raw.get("params", {})
    if not isinstance(raw_params, dict):
        raise v.error(
            ("vehicle", "params"),
            "expected a table of PX4 parameters, e.g. params = { COM_OBL_RC_ACT = 4 }, "
            f"got {_describe(raw_params)}",
        )
    for pname, pval in raw_params.items():
        if not re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", pname):
            raise v.error(
                ("vehicle", "params", pname),
                "expected an upper-case PX4 parameter name of at most 16 characters",
            )
        vparams[pname] = v.number(pval, ("vehicle", "params", pname))
    defaults = ScenarioVehicle()
    clock = v.string(veh_raw.get("clock", defaults.clock), ("vehicle", "clock"), choices=CLOCKS)
    if "speed" in veh_raw and clock != "realtime":
        raise v.error(
            ("vehicle", "speed"),
            'speed applies to clock = "realtime" only '
            "(lockstep runs as fast as both processes allow)",
        )
    vehicle = ScenarioVehicle(
        aircraft=v.string(
            veh_raw.get("aircraft", defaults.aircraft),
            ("vehicle", "aircraft"),
            pattern=r"[A-Za-z0-9_.-]+",
        ),
        clock=clock,
        speed=v.number(
            veh_raw.get("speed", defaults.speed),
            ("vehicle", "speed"),
            min=0,
            min_exclusive=True,
            max=10000,
        ),
        physics_hz=v.number(
            veh_raw.get("physics_hz", defaults.physics_hz),
            ("vehicle", "physics_hz"),
            min=1,
            max=10000,
        ),
        control_hz=v.number(
            veh_raw.get("control_hz", defaults.control_hz),
            ("vehicle", "control_hz"),
            min=0.1,
            max=1000,
        ),
        noise_free=noise_free,
        params=vparams,
        flavor=v.string(
            veh_raw.get("flavor", defaults.flavor), ("vehicle", "flavor"), choices=FLAVORS
        ),
    )
    ratio = vehicle.physics_hz / vehicle.control_hz
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise v.error(
            ("vehicle", "control_hz"),
            f"physics_hz ({vehicle.physics_hz:g}) must be an integer multiple of "
            f"control_hz ({vehicle.control_hz:g})",
        )
    return vehicle
