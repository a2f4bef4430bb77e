"""Scenario files: TOML -> validated :class:`Scenario`, or a :class:`ScenarioError`.

The format is documented in ``docs/scenarios.md``. Validation is strict: unknown keys are
errors, every value is type- and range-checked, and each error names the file, the key (dotted
path with array indices) and, where it can be found, the line.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import math
import re
import shlex
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harness.scenario.criteria import Criterion, CriterionSyntaxError, parse_criterion
from harness.scenario.errors import ScenarioError
from harness.scenario.metrics import SetpointSchedule

FLAVORS = ("px4", "ardupilot")
CLOCKS = ("lockstep", "realtime")
#: flags that ``sitl run`` adds to the controller command line itself
RUNNER_CONTROLLER_FLAGS = ("--connect", "--log", "--duration")
#: controller flags that carry a constant setpoint (checked against ``[[setpoints]]``)
SETPOINT_FLAGS = {
    "--setpoint-alt": "alt_m",
    "--setpoint-north": "north_m",
    "--setpoint-east": "east_m",
}


# --------------------------------------------------------------------------------------------
# Event types (the timeline). Issue 5 adds the perturbations here.


@dataclass(frozen=True)
class EventParam:
    kind: str  # "str" | "float" | "int" | "bool" | "choice"
    required: bool = False
    default: Any = None
    choices: tuple[str, ...] = ()
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class EventType:
    """One kind of timeline event.

    ``span`` is ``"instant"`` (no ``duration_s``/``until_s`` allowed), ``"interval"`` (one of them
    required) or ``"either"``. ``handled_by`` says who executes it: ``"runner"`` (``sitl run``
    itself, e.g. signals to the controller process), ``"vehicle"`` (``sitl vehicle --scenario``)
    or ``"none"`` (a marker for plots and windows).
    """

    name: str
    description: str
    handled_by: str
    span: str = "either"
    params: Mapping[str, EventParam] = field(default_factory=dict)


def _f(default: float | None = None, *, required: bool = False, min=None, max=None) -> EventParam:
    return EventParam("float", required=required, default=default, min=min, max=max)


#: measurement channels of the sensor_* events (implemented in harness/events/channels.py)
CHANNEL_NAMES = (
    "alt", "north", "east",
    "estimate.alt", "estimate.north", "estimate.east", "estimate.vn", "estimate.ve",
    "estimate.vd", "estimate.roll", "estimate.pitch", "estimate.yaw",
    "baro.alt", "rangefinder.distance",
    "gps.north", "gps.east", "gps.alt", "gps.vn", "gps.ve", "gps.vd",
    "imu.accel_x", "imu.accel_y", "imu.accel_z", "imu.gyro_x", "imu.gyro_y", "imu.gyro_z",
)  # fmt: skip


def _vehicle_event_types() -> list[EventType]:
    """The perturbations executed by the vehicle (``harness/events``), see docs/scenarios.md."""
    channel = EventParam("choice", default="alt", choices=CHANNEL_NAMES)
    # where a force or gust points: a named direction, or azimuth_deg (horizontal) overriding it
    heading = {
        "direction": EventParam(
            "choice", default="north", choices=("north", "east", "south", "west", "up", "down")
        ),
        "azimuth_deg": _f(min=-360.0, max=360.0),
    }
    link_dir = EventParam("choice", default="both", choices=("both", "to_vehicle", "to_controller"))
    sensor = [
        ("sensor_noise", "additive white noise on a measurement channel",
         {"std": _f(required=True, min=0.0),
          "distribution": EventParam("choice", default="gaussian",
                                     choices=("gaussian", "uniform"))}),
        ("sensor_bias", "a constant offset added to the channel", {"bias": _f(required=True)}),
        ("sensor_drift", "a ramp: rate_per_s x time since the start",
         {"rate_per_s": _f(required=True)}),
        ("sensor_spikes", "outliers of +-magnitude on a fraction of the samples",
         {"magnitude": _f(required=True), "probability": _f(0.05, min=0.0, max=1.0)}),
        ("sensor_stuck", "the channel reports value (default: its value at the start)",
         {"value": _f()}),
        ("sensor_freeze", "the channel holds its value at the start", {}),
        ("sensor_dropout", "no samples (probability 1) or a fraction of them lost",
         {"probability": _f(1.0, min=0.0, max=1.0)}),
        ("sensor_delay", "the channel reports what it measured delay_s earlier",
         {"delay_s": _f(required=True, min=0.0, max=10.0)}),
        ("sensor_clamp", "the channel clamped to [min, max] (input clamping)",
         {"min": _f(), "max": _f()}),
        ("sensor_scale", "the channel multiplied by gain", {"gain": _f(required=True)}),
    ]  # fmt: skip
    types = [
        EventType(name, desc, "vehicle", "interval", {"channel": channel, **params})
        for name, desc, params in sensor
    ]
    types += [
        EventType(
            "controller_pause",
            "the vehicle ignores new setpoints and holds the last command (lockstep keeps "
            "running; the offboard signal stays alive), then resumes",
            "vehicle",
            "interval",
        ),
        EventType(
            "push",
            "an external force of force_n newtons in a direction (or azimuth_deg from north, "
            "horizontal) at the CG for the event's duration",
            "vehicle",
            "interval",
            {
                "force_n": _f(required=True, min=0.0, max=200.0),
                **heading,
            },
        ),
        EventType(
            "impulse",
            "an impulse of impulse_ns newton seconds, delivered over one control tick",
            "vehicle",
            "instant",
            {
                "impulse_ns": _f(required=True, min=0.0, max=50.0),
                **heading,
            },
        ),
        EventType(
            "wind",
            "steady wind (JSBSim atmosphere): speed_mps blowing from from_deg (meteorological, "
            "0 = from north), plus down_mps; an interval restores the previous wind at its end",
            "vehicle",
            "either",
            {
                "speed_mps": _f(required=True, min=0.0, max=40.0),
                "from_deg": _f(0.0, min=-360.0, max=360.0),
                "down_mps": _f(0.0, min=-10.0, max=10.0),
            },
        ),
        EventType(
            "turbulence",
            "JSBSim turbulence: milspec or tustin (Dryden spectrum, MIL-F-8785C) with "
            "wind_20ft_mps and severity (probability-of-exceedance index 1-7), or culp with gain",
            "vehicle",
            "interval",
            {
                "model": EventParam(
                    "choice", default="milspec", choices=("milspec", "tustin", "culp")
                ),
                "wind_20ft_mps": _f(5.0, min=0.0, max=40.0),
                "severity": EventParam("int", default=3, min=0, max=7),
                "gain": _f(1.0, min=0.0, max=10.0),
            },
        ),
        EventType(
            "gust",
            "JSBSim cosine gust: magnitude_mps towards direction, ramping up over rise_s, "
            "steady for the event's duration, down over decay_s",
            "vehicle",
            "either",
            {
                "magnitude_mps": _f(required=True, min=0.0, max=40.0),
                **heading,
                "rise_s": _f(0.5, min=0.0),
                "decay_s": _f(0.5, min=0.0),
            },
        ),
        EventType(
            "payload",
            "extra payload mass_kg at the CG (an interval drops it at the end)",
            "vehicle",
            "either",
            {"mass_kg": _f(required=True, min=0.0, max=5.0)},
        ),
        EventType(
            "motor_fault",
            "motor (1 FR, 2 AL, 3 FL, 4 AR) at thrust_scale of its thrust (0 = out), like "
            "ArduPilot SIM_ENGINE_FAIL / SIM_ENGINE_MUL",
            "vehicle",
            "either",
            {
                "motor": EventParam("int", default=1, min=1, max=4),
                "thrust_scale": _f(0.0, min=0.0, max=1.0),
            },
        ),
        EventType(
            "thrust_clamp",
            "the collective thrust command clamped to [min_norm, max_norm]",
            "vehicle",
            "interval",
            {"min_norm": _f(0.0, min=0.0, max=1.0), "max_norm": _f(1.0, min=0.0, max=1.0)},
        ),
        EventType(
            "setpoint_offset",
            "the controller's target moves by alt_m/north_m/east_m: the vehicle reports its "
            "position shifted by minus the offset (the metrics' setpoint moves with it)",
            "vehicle",
            "interval",
            {
                "alt_m": _f(0.0, min=-100.0, max=100.0),
                "north_m": _f(0.0, min=-100.0, max=100.0),
                "east_m": _f(0.0, min=-100.0, max=100.0),
            },
        ),
        EventType(
            "link_fault",
            "MAVLink link between vehicle and controller: latency_s + jitter_s (uniform, "
            "order kept) and loss (probability per datagram), in sim time, seeded",
            "vehicle",
            "interval",
            {
                "latency_s": _f(0.0, min=0.0, max=5.0),
                "jitter_s": _f(0.0, min=0.0, max=5.0),
                "loss": _f(0.0, min=0.0, max=1.0),
                "direction": link_dir,
            },
        ),
        EventType(
            "link_outage",
            "the MAVLink link is cut (burst outage): nothing passes in direction",
            "vehicle",
            "interval",
            {"direction": link_dir},
        ),
    ]
    return types


def exclusive_key(event: Event) -> tuple | None:
    """Events with the same key cannot overlap in time (they set the same thing)."""
    t, p = event.type, event.params
    if t in ("controller_pause", "wind", "turbulence", "payload", "thrust_clamp", "gust"):
        return (t,)
    if t == "motor_fault":
        return (t, p["motor"])
    if t in ("sensor_stuck", "sensor_freeze"):
        return ("sensor_stuck", p["channel"])
    if t in ("link_outage", "link_fault"):
        return ("link", t)
    return None


EVENT_TYPES: dict[str, EventType] = {
    t.name: t
    for t in [
        EventType(
            "marker",
            "a labelled mark on the timeline (plots, criteria windows); no effect",
            "none",
            "either",
            {"label": EventParam("str", default="")},
        ),
        EventType(
            "controller_kill",
            "sitl run sends a signal to the controller process (default SIGKILL): "
            "link loss as the vehicle sees it",
            "runner",
            "instant",
            {"signal": EventParam("choice", default="KILL", choices=("KILL", "TERM", "INT"))},
        ),
        EventType(
            "controller_stop",
            "sitl run freezes the controller process (SIGSTOP) and resumes it (SIGCONT) "
            "at the event end",
            "runner",
            "interval",
        ),
        *_vehicle_event_types(),
    ]
}


@dataclass(frozen=True)
class Event:
    index: int
    type: str
    t_s: float
    end_s: float  # == t_s for an instant event
    params: dict[str, Any]
    label: str

    @property
    def handled_by(self) -> str:
        return EVENT_TYPES[self.type].handled_by

    def to_json(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "type": self.type,
            "t_s": self.t_s,
            "end_s": self.end_s,
            "params": self.params,
            "label": self.label,
        }


# --------------------------------------------------------------------------------------------
# The validated scenario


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


@dataclass(frozen=True)
class ControllerConfig:
    command: tuple[str, ...]
    schedule_flag: str | None = None


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    path: Path | None
    sha256: str
    seed: int
    duration_s: float
    timeout_wall_s: float | None
    vehicle: ScenarioVehicle
    controller: ControllerConfig
    setpoints: SetpointSchedule
    events: tuple[Event, ...]
    criteria: tuple[Criterion, ...]
    source: str = field(repr=False, default="")
    alt_reference: str = "agl"
    #: what the metrics measure against: ``setpoints`` plus the setpoint_offset events
    reference: SetpointSchedule | None = None
    #: free-form labels, e.g. ``"slow"`` (the regression suite leaves those out by default)
    tags: tuple[str, ...] = ()

    @property
    def metric_setpoints(self) -> SetpointSchedule:
        return self.reference if self.reference is not None else self.setpoints


# --------------------------------------------------------------------------------------------
# Locating keys in the source (tomllib gives values, not positions)

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_KEY = r"""(?:[A-Za-z0-9_-]+|"[^"]*"|'[^']*')"""
_KEYLINE = re.compile(rf"^\s*({_KEY}(?:\s*\.\s*{_KEY})*)\s*=")


def _split_dotted(text: str) -> tuple[str, ...]:
    parts = re.findall(r"""[A-Za-z0-9_-]+|"[^"]*"|'[^']*'""", text)
    return tuple(p.strip("\"'") for p in parts)


class _Locator:
    """Maps key paths like ``("events", 1, "t_s")`` to 1-based line numbers, best effort."""

    def __init__(self, source: str) -> None:
        self.lines: dict[tuple[Any, ...], int] = {}
        self.source_lines = source.splitlines()
        table: tuple[Any, ...] = ()
        counts: dict[tuple[Any, ...], int] = {}
        in_multiline = False
        for n, line in enumerate(self.source_lines, start=1):
            if in_multiline:
                if line.count('"""') % 2 == 1 or line.count("'''") % 2 == 1:
                    in_multiline = False
                continue
            m = _HEADER.match(line)
            if m and not _KEYLINE.match(line):
                name = _split_dotted(m.group(2))
                if m.group(1) == "[[":
                    idx = counts.get(name, 0)
                    counts[name] = idx + 1
                    table = (*name, idx)
                else:
                    table = name
                self.lines.setdefault(table, n)
                continue
            k = _KEYLINE.match(line)
            if k:
                path = (*table, *_split_dotted(k.group(1)))
                self.lines.setdefault(path, n)
                rest = line[k.end() :]
                if rest.count('"""') % 2 == 1 or rest.count("'''") % 2 == 1:
                    in_multiline = True

    def line_of(self, path: Sequence[Any], value: Any = None) -> int | None:
        path = tuple(path)
        # array element of an inline array: find the element's text after the key line
        if path and isinstance(path[-1], int) and path not in self.lines and isinstance(value, str):
            start = self.lines.get(path[:-1])
            if start is not None:
                needle = value.strip()
                for n in range(start, min(start + 200, len(self.source_lines)) + 1):
                    if needle and needle in self.source_lines[n - 1]:
                        return n
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return None


def _dotted(path: Sequence[Any]) -> str:
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


def _describe(value: Any) -> str:
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    kind = {
        bool: "boolean",
        int: "integer",
        float: "float",
        str: "string",
        list: "array",
        dict: "table",
    }.get(type(value), type(value).__name__)
    return f"{text} ({kind})"


# --------------------------------------------------------------------------------------------
# Validation


class _Validator:
    def __init__(self, file: str, source: str) -> None:
        self.file = file
        self.loc = _Locator(source)

    def error(self, path: Sequence[Any], message: str, value: Any = None) -> ScenarioError:
        return ScenarioError(
            message, file=self.file, key=_dotted(path) or None, line=self.loc.line_of(path, value)
        )

    def table(
        self, value: Any, path: Sequence[Any], allowed: Sequence[str], required: Sequence[str] = ()
    ) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.error(path, f"expected a table, got {_describe(value)}")
        for key in value:
            if key not in allowed:
                raise self.error((*path, key), f"unknown key; allowed here: {', '.join(allowed)}")
        for key in required:
            if key not in value:
                where = f"[{_dotted(path)}]" if path else "the top level"
                raise self.error(path, f"missing required key '{key}' in {where}")
        return value

    def number(
        self,
        value: Any,
        path: Sequence[Any],
        *,
        min: float | None = None,
        max: float | None = None,
        min_exclusive: bool = False,
        integer: bool = False,
    ) -> float:
        what = "an integer" if integer else "a number"
        rng = []
        if min is not None:
            rng.append(f"{'>' if min_exclusive else '>='} {min:g}")
        if max is not None:
            rng.append(f"<= {max:g}")
        expected = what + (" " + " and ".join(rng) if rng else "")
        ok_type = isinstance(value, int) if integer else isinstance(value, int | float)
        if isinstance(value, bool) or not ok_type:
            raise self.error(path, f"expected {expected}, got {_describe(value)}", value)
        if not math.isfinite(value):
            raise self.error(path, f"expected {expected}, got {value!r}")
        if min is not None and (value <= min if min_exclusive else value < min):
            raise self.error(path, f"expected {expected}, got {value!r}")
        if max is not None and value > max:
            raise self.error(path, f"expected {expected}, got {value!r}")
        return value if integer else float(value)

    def string(
        self,
        value: Any,
        path: Sequence[Any],
        *,
        choices: Sequence[str] = (),
        pattern: str | None = None,
        nonempty: bool = False,
    ) -> str:
        if not isinstance(value, str):
            raise self.error(path, f"expected a string, got {_describe(value)}")
        if choices and value not in choices:
            raise self.error(
                path, f"expected one of {', '.join(map(repr, choices))}, got {value!r}", value
            )
        if nonempty and not value.strip():
            raise self.error(path, "expected a non-empty string", value)
        if pattern and not re.fullmatch(pattern, value):
            raise self.error(path, f"expected a string matching {pattern}, got {value!r}", value)
        return value

    def array(self, value: Any, path: Sequence[Any]) -> list[Any]:
        if not isinstance(value, list):
            raise self.error(path, f"expected an array, got {_describe(value)}")
        return value


TOP_KEYS = ("scenario", "vehicle", "controller", "setpoints", "events", "criteria")
SCENARIO_KEYS = (
    "name", "description", "seed", "duration_s", "timeout_wall_s", "alt_reference", "tags",
)  # fmt: skip
TAG_PATTERN = r"[a-z][a-z0-9_-]{0,31}"
ALT_REFERENCES = ("agl", "origin")


def _parse_command(v: _Validator, value: Any, path: tuple[Any, ...]) -> tuple[str, ...]:
    if isinstance(value, str):
        try:
            argv = shlex.split(value)
        except ValueError as exc:
            raise v.error(path, f"cannot split the command line: {exc}", value) from None
    elif isinstance(value, list):
        argv = [v.string(a, (*path, i)) for i, a in enumerate(value)]
    else:
        raise v.error(path, f"expected a string or an array of strings, got {_describe(value)}")
    if not argv:
        raise v.error(path, 'expected a non-empty command line, e.g. "fly pid --setpoint-alt 2"')
    for arg in argv:
        flag = arg.split("=", 1)[0]
        if flag in RUNNER_CONTROLLER_FLAGS:
            raise v.error(
                path,
                f"{flag} is set by sitl run itself; remove it from the command",
                value if isinstance(value, str) else None,
            )
    return tuple(argv)


def _command_setpoint(argv: Sequence[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for i, arg in enumerate(argv):
        flag, _, inline = arg.partition("=")
        if flag in SETPOINT_FLAGS:
            text = inline if inline else (argv[i + 1] if i + 1 < len(argv) else "")
            try:
                out[SETPOINT_FLAGS[flag]] = float(text)
            except ValueError:
                continue
    return out


def _event_params(v: _Validator, etype: EventType, raw: Any, path: tuple[Any, ...]) -> dict:
    raw = {} if raw is None else raw
    v.table(raw, path, tuple(etype.params))
    out: dict[str, Any] = {}
    for name, spec in etype.params.items():
        ppath = (*path, name)
        if name not in raw:
            if spec.required:
                raise v.error(
                    path, f"missing required parameter '{name}' for event type '{etype.name}'"
                )
            out[name] = spec.default
            continue
        value = raw[name]
        if spec.kind == "choice":
            out[name] = v.string(value, ppath, choices=spec.choices)
        elif spec.kind == "str":
            out[name] = v.string(value, ppath)
        elif spec.kind == "bool":
            if not isinstance(value, bool):
                raise v.error(ppath, f"expected true or false, got {_describe(value)}", value)
            out[name] = value
        else:
            out[name] = v.number(
                value, ppath, min=spec.min, max=spec.max, integer=spec.kind == "int"
            )
    return out


def _check_event_params(v: _Validator, type_name: str, params: dict, path: tuple) -> None:
    """Constraints between the parameters of one event."""
    if type_name == "sensor_clamp":
        lo, hi = params["min"], params["max"]
        if lo is None and hi is None:
            raise v.error(path, "sensor_clamp needs min, max or both")
        if lo is not None and hi is not None and not lo < hi:
            raise v.error((*path, "max"), f"expected max > min, got min = {lo:g}, max = {hi:g}")
    if type_name == "thrust_clamp" and not params["min_norm"] < params["max_norm"]:
        raise v.error(
            (*path, "max_norm"),
            f"expected max_norm > min_norm, got min_norm = {params['min_norm']:g}, "
            f"max_norm = {params['max_norm']:g}",
        )
    if type_name == "setpoint_offset" and not any(
        params[k] for k in ("alt_m", "north_m", "east_m")
    ):
        raise v.error(path, "setpoint_offset needs a non-zero alt_m, north_m or east_m")


def reference_setpoints(setpoints: SetpointSchedule, events: Sequence[Event]) -> SetpointSchedule:
    """The setpoint schedule with the offsets of ``setpoint_offset`` events added (metrics)."""
    offsets = [e for e in events if e.type == "setpoint_offset"]
    if not offsets:
        return setpoints
    times = sorted({0.0, *setpoints.t_s.tolist(), *(e.t_s for e in offsets),
                    *(e.end_s for e in offsets)})  # fmt: skip
    rows = []
    for t in times:
        alt, north, east = (float(a[0]) for a in setpoints.at(np.array([t])))
        for e in offsets:
            if e.t_s <= t < e.end_s:
                alt += e.params["alt_m"]
                north += e.params["north_m"]
                east += e.params["east_m"]
        rows.append((t, alt, north, east))
    return SetpointSchedule.from_rows(rows)


def _validate(data: dict[str, Any], v: _Validator, path: Path | None, source: str) -> Scenario:
    for key in data:
        if key in SCENARIO_KEYS:
            raise v.error((key,), f"'{key}' belongs in the [scenario] table")
    v.table(data, (), TOP_KEYS, ("scenario",))

    sc = v.table(data["scenario"], ("scenario",), SCENARIO_KEYS, ("name", "duration_s"))
    name = v.string(sc["name"], ("scenario", "name"), pattern=r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
    description = v.string(sc.get("description", ""), ("scenario", "description"))
    tags = tuple(
        v.string(tag, ("scenario", "tags", i), pattern=TAG_PATTERN)
        for i, tag in enumerate(v.array(sc.get("tags", []), ("scenario", "tags")))
    )
    alt_reference = v.string(
        sc.get("alt_reference", "agl"), ("scenario", "alt_reference"), choices=ALT_REFERENCES
    )

    duration_s = v.number(
        sc["duration_s"], ("scenario", "duration_s"), min=0, min_exclusive=True, max=86400
    )
    seed = v.number(sc.get("seed", 0), ("scenario", "seed"), min=0, max=2**63 - 1, integer=True)
    timeout = sc.get("timeout_wall_s")
    if timeout is not None:
        timeout = v.number(timeout, ("scenario", "timeout_wall_s"), min=0, min_exclusive=True)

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

    v.table(data, (), TOP_KEYS, ("controller",))
    ctl = v.table(data["controller"], ("controller",), ("command", "schedule_flag"), ("command",))
    argv = _parse_command(v, ctl["command"], ("controller", "command"))
    schedule_flag = ctl.get("schedule_flag")
    if schedule_flag is not None:
        schedule_flag = v.string(
            schedule_flag, ("controller", "schedule_flag"), pattern=r"--[A-Za-z0-9][A-Za-z0-9-]*"
        )
    cmd_sp = _command_setpoint(argv)

    # setpoints
    if "setpoints" in data:
        rows = []
        sps = v.array(data["setpoints"], ("setpoints",))
        if not sps:
            raise v.error(("setpoints",), "expected at least one [[setpoints]] entry")
        prev = {"alt_m": None, "north_m": 0.0, "east_m": 0.0}
        last_t = -math.inf
        for i, raw in enumerate(sps):
            p = ("setpoints", i)
            v.table(raw, p, ("t_s", "alt_m", "north_m", "east_m"), ("t_s",))
            t = v.number(raw["t_s"], (*p, "t_s"), min=0)
            if i == 0 and t != 0:
                raise v.error((*p, "t_s"), f"the first setpoint must start at t_s = 0, got {t:g}")
            if t <= last_t:
                raise v.error(
                    (*p, "t_s"), f"setpoint times must increase, got {t:g} after {last_t:g}"
                )
            if t >= duration_s:
                raise v.error((*p, "t_s"), f"expected t_s < duration_s ({duration_s:g}), got {t:g}")
            last_t = t
            for k in ("alt_m", "north_m", "east_m"):
                if k in raw:
                    lo = -1000.0
                    prev[k] = v.number(raw[k], (*p, k), min=lo, max=10000)
            if prev["alt_m"] is None:
                raise v.error(p, "missing required key 'alt_m' in the first [[setpoints]] entry")
            rows.append((t, prev["alt_m"], prev["north_m"], prev["east_m"]))
        setpoints = SetpointSchedule.from_rows(rows)
        varying = len({r[1:] for r in rows}) > 1
        if varying and schedule_flag is None:
            raise v.error(
                ("controller", "schedule_flag"),
                "the setpoints change over time but controller.schedule_flag is not "
                "set, so the controller would never see the schedule (e.g. "
                'schedule_flag = "--setpoint-schedule")',
            )
        first = dict(zip(("alt_m", "north_m", "east_m"), rows[0][1:], strict=True))
        for key, val in cmd_sp.items():
            if not math.isclose(val, first[key], abs_tol=1e-9):
                flag = next(f for f, k in SETPOINT_FLAGS.items() if k == key)
                raise v.error(
                    ("setpoints", 0, key),
                    f"setpoints[0].{key} = {first[key]:g} disagrees with the "
                    f"controller command's {flag} {val:g}",
                )
    else:
        if "alt_m" not in cmd_sp:
            raise v.error(
                ("setpoints",),
                "no [[setpoints]] and no --setpoint-alt in controller.command: the "
                "metrics need to know the setpoint",
            )
        setpoints = SetpointSchedule.constant(
            cmd_sp["alt_m"], cmd_sp.get("north_m", 0.0), cmd_sp.get("east_m", 0.0)
        )

    # events
    events: list[Event] = []
    for i, raw in enumerate(v.array(data.get("events", []), ("events",))):
        p = ("events", i)
        v.table(
            raw, p, ("t_s", "duration_s", "until_s", "type", "params", "label"), ("t_s", "type")
        )
        type_name = v.string(raw["type"], (*p, "type"))
        etype = EVENT_TYPES.get(type_name)
        if etype is None:
            raise v.error(
                (*p, "type"),
                f"unknown event type {type_name!r}; known types: {', '.join(sorted(EVENT_TYPES))}",
                type_name,
            )
        t = v.number(raw["t_s"], (*p, "t_s"), min=0, max=duration_s)
        if "duration_s" in raw and "until_s" in raw:
            raise v.error((*p, "until_s"), "give either duration_s or until_s, not both")
        if "duration_s" in raw:
            end = t + v.number(raw["duration_s"], (*p, "duration_s"), min=0, min_exclusive=True)
        elif "until_s" in raw:
            end = v.number(raw["until_s"], (*p, "until_s"), min=t, min_exclusive=True)
        else:
            end = t
        if end > duration_s + 1e-9:
            key = "duration_s" if "duration_s" in raw else "until_s"
            raise v.error(
                (*p, key), f"event ends at {end:g} s, after the run's duration_s ({duration_s:g})"
            )
        if etype.span == "instant" and end != t:
            raise v.error(
                p, f"event type '{type_name}' is instantaneous: remove duration_s/until_s"
            )
        if etype.span == "interval" and end == t:
            raise v.error(p, f"event type '{type_name}' needs duration_s or until_s")
        params = _event_params(v, etype, raw.get("params"), (*p, "params"))
        _check_event_params(v, type_name, params, (*p, "params"))
        label = v.string(raw.get("label", ""), (*p, "label"))
        events.append(Event(i, type_name, t, end, params, label or type_name))
    # vehicle events that set the same thing cannot overlap
    by_key: dict[tuple, list[Event]] = {}
    for e in events:
        key = exclusive_key(e)
        if key is not None:
            by_key.setdefault(key, []).append(e)
    for group in by_key.values():
        for a, b in itertools.pairwise(sorted(group, key=lambda e: (e.t_s, e.index))):
            if b.t_s < a.end_s or b.t_s == a.t_s:
                raise v.error(
                    ("events", b.index, "t_s"),
                    f"overlaps events[{a.index}] ({a.type} at {a.t_s:g}-{a.end_s:g} s), which "
                    f"sets the same thing; expected t_s >= {a.end_s:g}",
                )
    # events of the same process-level kind cannot overlap (stopping a stopped process ...)
    runner_events = sorted((e for e in events if e.handled_by == "runner"), key=lambda e: e.t_s)
    for a, b in itertools.pairwise(runner_events):
        if b.t_s < a.end_s or (a.type == "controller_kill" and b.t_s >= a.t_s):
            raise v.error(
                ("events", b.index),
                f"overlaps events[{a.index}] ({a.type} at {a.t_s:g}-{a.end_s:g} s): "
                "controller events cannot coexist",
            )

    # criteria
    criteria: list[Criterion] = []
    spans = [(e.t_s, e.end_s) for e in events]
    for i, raw in enumerate(v.array(data.get("criteria", []), ("criteria",))):
        p: tuple[Any, ...] = ("criteria", i)
        about = ""
        if isinstance(raw, dict):
            v.table(raw, p, ("expr", "description"), ("expr",))
            text = v.string(raw["expr"], (*p, "expr"))
            if "description" in raw:
                about = v.string(raw["description"], (*p, "description"))
            p = (*p, "expr")
        else:
            text = v.string(raw, p)
        try:
            crit = parse_criterion(text, duration_s=duration_s, events=spans)
        except CriterionSyntaxError as exc:
            raise v.error(p, f"{exc.message} in {text!r}", text) from None
        criteria.append(dataclasses.replace(crit, description=about) if about else crit)

    return Scenario(
        name=name,
        description=description,
        path=path,
        sha256=hashlib.sha256(source.encode()).hexdigest(),
        seed=int(seed),
        duration_s=duration_s,
        timeout_wall_s=timeout,
        vehicle=vehicle,
        controller=ControllerConfig(argv, schedule_flag),
        setpoints=setpoints,
        events=tuple(events),
        criteria=tuple(criteria),
        source=source,
        alt_reference=alt_reference,
        reference=reference_setpoints(setpoints, events),
        tags=tags,
    )


_TOML_POS = re.compile(r"\(at line (\d+), column (\d+)\)")


def loads_scenario(source: str, file: str = "<string>", path: Path | None = None) -> Scenario:
    """Validate scenario TOML text; raises :class:`ScenarioError` for anything wrong."""
    try:
        data = tomllib.loads(source)
    except tomllib.TOMLDecodeError as exc:
        text = str(exc)
        m = _TOML_POS.search(text)
        line = int(m.group(1)) if m else None
        col = int(m.group(2)) if m else None
        msg = _TOML_POS.sub("", text).strip()
        raise ScenarioError(f"invalid TOML: {msg}", file=file, line=line, column=col) from None
    except RecursionError:
        raise ScenarioError("invalid TOML: nested too deeply", file=file) from None
    try:
        return _validate(data, _Validator(file, source), path, source)
    except ScenarioError:
        raise
    except RecursionError:
        raise ScenarioError("scenario nested too deeply", file=file) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(
            f"cannot read the scenario file: {exc.strerror or exc}", file=str(path)
        ) from None
    try:
        source = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"not UTF-8 text (byte {exc.start})", file=str(path)) from None
    return loads_scenario(source, file=str(path), path=p.resolve())


def override(scenario: Scenario, **changes: Any) -> Scenario:
    """A copy with some top-level fields replaced (e.g. ``seed`` from ``sitl run --seed``)."""
    from dataclasses import replace

    return replace(scenario, **changes)
