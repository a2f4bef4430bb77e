"""The ``[scenario]`` table: name, description, tags, seed, duration, wall-clock timeout and
the altitude reference."""

from __future__ import annotations

from typing import Any

from harness.scenario.validation import _Validator

SCENARIO_KEYS = (
    "name", "description", "seed", "duration_s", "timeout_wall_s", "alt_reference", "tags",
)  # fmt: skip
TAG_PATTERN = r"[a-z][a-z0-9_-]{0,31}"
ALT_REFERENCES = ("agl", "origin")


def parse_scenario_table(v: _Validator, data: dict[str, Any]) -> tuple:
    """``(name, description, tags, alt_reference, duration_s, seed, timeout_wall_s)``."""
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
    return name, description, tags, alt_reference, duration_s, seed, timeout
