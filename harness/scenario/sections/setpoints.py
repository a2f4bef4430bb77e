"""``[[setpoints]]``: the setpoint schedule (or the command's constant setpoint), and the
reference the metrics measure against (setpoints plus ``setpoint_offset`` events)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from harness.scenario.metrics import SetpointSchedule
from harness.scenario.sections.controller import SETPOINT_FLAGS
from harness.scenario.sections.events import Event
from harness.scenario.validation import _Validator


def parse_setpoints(
    v: _Validator,
    data: dict[str, Any],
    duration_s: float,
    schedule_flag: str | None,
    cmd_sp: dict[str, float],
) -> SetpointSchedule:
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
    return setpoints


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
