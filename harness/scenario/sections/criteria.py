"""``criteria``: pass/fail expressions (strings or ``{expr, description}`` tables)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from harness.scenario.criteria import Criterion, CriterionSyntaxError, parse_criterion
from harness.scenario.sections.events import Event
from harness.scenario.validation import _Validator


def parse_criteria(
    v: _Validator, data: dict[str, Any], duration_s: float, events: Sequence[Event]
) -> list[Criterion]:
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
    return criteria
