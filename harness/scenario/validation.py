"""The checker every section parser uses: typed, range-checked values whose errors name the
file, the dotted key and the line (:class:`_Validator`, with :class:`_Locator` for the lines).

Split off from the loader so that each section module (:mod:`harness.scenario.sections`) can
use it without importing the loader.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

from harness.scenario.errors import ScenarioError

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
