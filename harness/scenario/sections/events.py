"""``[[events]]``: the timeline events, their parameters and the overlap rules."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

from harness.scenario.sections.event_types import EVENT_TYPES, SUPPORTED_FAILURES, EventType
from harness.scenario.validation import _describe, _Validator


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
    if t in ("position_setpoint", "velocity_setpoint"):
        return ("setpoint_stream",)  # one target stream at a time
    return None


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
    if type_name == "failure":
        unit, failure = params["unit"], params["failure"]
        if failure not in SUPPORTED_FAILURES[unit]:
            raise v.error(
                (*path, "failure"),
                f"unit {unit!r} cannot fail {failure!r} here; it has "
                f"{', '.join(SUPPORTED_FAILURES[unit])}",
                failure,
            )
        if params["instance"] and unit != "motor" and params["instance"] != 1:
            raise v.error(
                (*path, "instance"),
                f"instance {params['instance']}: a {unit} has one instance here (0 or 1; "
                "motors 1-4)",
            )
    if type_name == "setpoint_offset" and not any(
        params[k] for k in ("alt_m", "north_m", "east_m")
    ):
        raise v.error(path, "setpoint_offset needs a non-zero alt_m, north_m or east_m")


def parse_events(v: _Validator, data: dict[str, Any], duration_s: float) -> list[Event]:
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
    return events
