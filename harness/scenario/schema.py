"""Scenario files: TOML -> validated :class:`Scenario`, or a :class:`ScenarioError`.

The format is documented in ``docs/scenarios.md``. Validation is strict: unknown keys are
errors, every value is type- and range-checked, and each error names the file, the key (dotted
path with array indices) and, where it can be found, the line.

Each section of the format is parsed by its own module in :mod:`harness.scenario.sections`;
this module is the loader (TOML, the top-level checks, the sections in file order) and keeps
every name it had before the split importable from here.
"""

from __future__ import annotations

import hashlib
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.scenario.criteria import Criterion
from harness.scenario.errors import ScenarioError
from harness.scenario.metrics import SetpointSchedule
from harness.scenario.sections.controller import (
    RUNNER_CONTROLLER_FLAGS,
    SETPOINT_FLAGS,
    ControllerConfig,
    parse_controller,
)
from harness.scenario.sections.criteria import parse_criteria
from harness.scenario.sections.event_types import CHANNEL_NAMES, EVENT_TYPES, EventParam, EventType
from harness.scenario.sections.events import Event, exclusive_key, parse_events
from harness.scenario.sections.meta import (
    ALT_REFERENCES,
    SCENARIO_KEYS,
    TAG_PATTERN,
    parse_scenario_table,
)
from harness.scenario.sections.setpoints import parse_setpoints, reference_setpoints
from harness.scenario.sections.vehicle import CLOCKS, FLAVORS, ScenarioVehicle, parse_vehicle
from harness.scenario.validation import _Validator

__all__ = [
    "ALT_REFERENCES", "CHANNEL_NAMES", "CLOCKS", "EVENT_TYPES", "FLAVORS",
    "RUNNER_CONTROLLER_FLAGS", "SCENARIO_KEYS", "SETPOINT_FLAGS", "TAG_PATTERN", "TOP_KEYS",
    "ControllerConfig", "Event", "EventParam", "EventType", "Scenario", "ScenarioVehicle",
    "exclusive_key", "load_scenario", "loads_scenario", "override", "reference_setpoints",
]  # fmt: skip

TOP_KEYS = ("scenario", "vehicle", "controller", "setpoints", "events", "criteria")


# --------------------------------------------------------------------------------------------
# The validated scenario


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


def _validate(data: dict[str, Any], v: _Validator, path: Path | None, source: str) -> Scenario:
    for key in data:
        if key in SCENARIO_KEYS:
            raise v.error((key,), f"'{key}' belongs in the [scenario] table")
    v.table(data, (), TOP_KEYS, ("scenario",))

    name, description, tags, alt_reference, duration_s, seed, timeout = parse_scenario_table(
        v, data
    )
    vehicle = parse_vehicle(v, data)
    v.table(data, (), TOP_KEYS, ("controller",))
    argv, schedule_flag, cmd_sp = parse_controller(v, data)
    setpoints = parse_setpoints(v, data, duration_s, schedule_flag, cmd_sp)
    events = parse_events(v, data, duration_s)
    criteria = parse_criteria(v, data, duration_s, events)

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
