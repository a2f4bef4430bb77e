"""Pass criteria: one expression per criterion, parsed when the scenario loads.

Grammar (whitespace free-form, keywords lower case)::

    criterion := "not" metric [window]                  # boolean metric must be false
               | metric [window]                        # boolean metric must be true
               | metric [window] OP NUMBER [window]     # numeric metric compared to a threshold
    metric    := NAME [ "(" [param ("," param)*] ")" ]
    param     := NAME "=" (time | NAME | STRING)
    window    := "over" "[" time "," time "]" ["s"]
    time      := base [("+" | "-") NUMBER]
    base      := NUMBER | "start" | "end" | "events" "[" INT "]" "." ("start" | "end")
    OP        := "<" | "<=" | ">" | ">=" | "==" | "!="

Examples: ``rmse_alt_m < 0.05 over [30, 90]``, ``not crashed``,
``airborne_fraction > 0.9 over [10, end]``,
``settling_time_s(band_m=0.1) < 3 over [events[0].end, end]``.

``start`` is 0, ``end`` is the scenario's ``duration_s``; ``events[i].start``/``.end`` are the
times of the scenario's i-th event (its ``t_s`` and ``t_s + duration_s`` / ``until_s``). Without a
window a metric covers the whole run. Windows must lie inside ``[0, duration_s]``.
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from harness.scenario.metrics import METRICS, MetricValue, RunData, evaluate_metric

OPS = {
    "<": operator.lt,
    "<=": operator.le,
    ">": operator.gt,
    ">=": operator.ge,
    "==": operator.eq,
    "!=": operator.ne,
}


class CriterionSyntaxError(ValueError):
    """Bad criterion text; ``column`` is the 1-based position inside the expression."""

    def __init__(self, message: str, column: int) -> None:
        super().__init__(message)
        self.message = message
        self.column = column


@dataclass(frozen=True)
class Criterion:
    text: str
    metric: str
    params: dict[str, Any] = field(default_factory=dict)
    window: tuple[float, float] = (0.0, math.inf)
    op: str | None = None  # None for boolean criteria
    threshold: float | None = None
    expect: bool = True  # for boolean criteria: the value that passes
    description: str = ""  # what the scenario's author meant (shown beside the verdict)

    def evaluate(self, data: RunData) -> CriterionResult:
        value = evaluate_metric(self.metric, data, self.window, self.params)
        if isinstance(value.value, float) and math.isnan(value.value):
            return CriterionResult(self, value, False, value.reason or "no value")
        if self.op is None:
            passed = bool(value.value) == self.expect
        else:
            passed = bool(OPS[self.op](value.value, self.threshold))
        return CriterionResult(self, value, passed, None)


@dataclass(frozen=True)
class CriterionResult:
    criterion: Criterion
    value: MetricValue
    passed: bool
    reason: str | None

    def to_json(self) -> dict[str, Any]:
        c = self.criterion
        return {
            "expr": c.text,
            **({"description": c.description} if c.description else {}),
            "metric": c.metric,
            "params": c.params,
            "window_s": list(c.window),
            "value": self.value.to_json(),
            "unit": METRICS[c.metric].unit,
            "op": c.op if c.op is not None else "==",
            "threshold": c.threshold if c.op is not None else c.expect,
            "verdict": "pass" if self.passed else "fail",
            **({"reason": self.reason} if self.reason else {}),
        }


_TOKEN = re.compile(
    r"""\s*(?:
        (?P<num>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
      | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
      | (?P<str>"[^"]*"|'[^']*')
      | (?P<op><=|>=|==|!=|<|>)
      | (?P<punct>[\[\](),=.+-])
    )""",
    re.VERBOSE,
)


@dataclass(frozen=True)
class _Tok:
    kind: str
    text: str
    col: int  # 1-based


def _tokenize(text: str) -> list[_Tok]:
    toks: list[_Tok] = []
    pos = 0
    while pos < len(text):
        if text[pos:].strip() == "":
            break
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            col = pos + len(text[pos:]) - len(text[pos:].lstrip()) + 1
            raise CriterionSyntaxError(f"unexpected character {text[col - 1]!r}", col)
        kind = m.lastgroup or "?"
        toks.append(_Tok(kind, m.group(kind), m.start(kind) + 1))
        pos = m.end()
    toks.append(_Tok("eof", "", len(text) + 1))
    return toks


class _Parser:
    def __init__(self, text: str, duration_s: float, events: Sequence[tuple[float, float]]) -> None:
        self.text = text
        self.toks = _tokenize(text)
        self.i = 0
        self.duration_s = duration_s
        self.events = list(events)

    # token helpers
    @property
    def tok(self) -> _Tok:
        return self.toks[self.i]

    def _err(self, msg: str, tok: _Tok | None = None) -> CriterionSyntaxError:
        tok = tok or self.tok
        found = "end of expression" if tok.kind == "eof" else repr(tok.text)
        return CriterionSyntaxError(f"{msg}, found {found} (column {tok.col})", tok.col)

    def _accept(self, text: str) -> bool:
        if self.tok.kind != "str" and self.tok.text == text:
            self.i += 1
            return True
        return False

    def _expect(self, text: str, what: str | None = None) -> _Tok:
        tok = self.tok
        if not self._accept(text):
            raise self._err(f"expected {what or repr(text)}")
        return tok

    def _number(self, what: str = "a number") -> float:
        tok = self.tok
        if tok.kind != "num":
            raise self._err(f"expected {what}")
        self.i += 1
        return float(tok.text)

    # grammar
    def parse(self) -> Criterion:
        expect = True
        if self._accept("not"):
            expect = False
        name_tok = self.tok
        if name_tok.kind != "name":
            raise self._err("expected a metric name")
        spec = METRICS.get(name_tok.text)
        if spec is None:
            raise CriterionSyntaxError(
                f"unknown metric {name_tok.text!r} (column {name_tok.col}); known: "
                + ", ".join(sorted(METRICS)),
                name_tok.col,
            )
        self.i += 1
        params = self._params(spec)
        missing = [n for n, p in spec.params.items() if p.default is None and n not in params]
        if missing:
            raise CriterionSyntaxError(
                f"{spec.name} needs " + ", ".join(f"{n}=..." for n in missing)
                + f" (column {name_tok.col}), e.g. {spec.name}("
                + ", ".join(f"{n}=events[0].start" for n in missing) + ")",
                name_tok.col,
            )  # fmt: skip
        window = self._window() if self.tok.text == "over" else None
        op = threshold = None
        if self.tok.kind == "op":
            if spec.kind == "bool":
                raise self._err(
                    f"{spec.name} is true/false: write '{spec.name}' or "
                    f"'not {spec.name}', not a comparison"
                )
            if not expect:
                raise self._err("'not' applies to true/false metrics only")
            op = self.tok.text
            self.i += 1
            threshold = self._number("a threshold number")
            if not math.isfinite(threshold):
                raise self._err("threshold must be finite")
            if self.tok.text == "over":
                if window is not None:
                    raise self._err("only one window allowed")
                window = self._window()
        elif spec.kind == "float":
            raise self._err(f"expected a comparison (< <= > >= == !=) for {spec.name}")
        if self.tok.kind != "eof":
            raise self._err("expected end of criterion")
        return Criterion(
            text=self.text.strip(),
            metric=spec.name,
            params=params,
            window=window if window is not None else (0.0, self.duration_s),
            op=op,
            threshold=threshold,
            expect=expect,
        )

    def _params(self, spec: Any) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if not self._accept("("):
            return out
        if self._accept(")"):
            return out
        while True:
            tok = self.tok
            if tok.kind != "name":
                raise self._err("expected a parameter name")
            pspec = spec.params.get(tok.text)
            if pspec is None:
                known = ", ".join(sorted(spec.params)) or "none"
                raise CriterionSyntaxError(
                    f"{spec.name} has no parameter {tok.text!r} (column {tok.col}); "
                    f"parameters: {known}",
                    tok.col,
                )
            if tok.text in out:
                raise self._err(f"parameter {tok.text!r} given twice", tok)
            self.i += 1
            self._expect("=")
            vtok = self.tok
            if pspec.kind == "choice":
                if vtok.kind not in ("name", "str"):
                    raise self._err(f"expected one of {', '.join(pspec.choices)}")
                value = vtok.text.strip("\"'")
                if value not in pspec.choices:
                    raise CriterionSyntaxError(
                        f"{tok.text} must be one of {', '.join(pspec.choices)}, not {value!r} "
                        f"(column {vtok.col})",
                        vtok.col,
                    )
                self.i += 1
            elif pspec.kind == "time":
                value = self._time()
            else:
                value = self._number(f"a number for {tok.text}")
                if pspec.min is not None and value < pspec.min:
                    raise CriterionSyntaxError(
                        f"{tok.text} must be >= {pspec.min:g} (column {vtok.col})", vtok.col
                    )
            out[tok.text] = value
            if self._accept(")"):
                return out
            self._expect(",", "',' or ')'")

    def _window(self) -> tuple[float, float]:
        self._expect("over")
        open_tok = self._expect("[", "'[' after 'over'")
        t0 = self._time()
        self._expect(",", "',' between window start and end")
        t1 = self._time()
        self._expect("]", "']' closing the window")
        self._accept("s")
        if not t0 < t1:
            raise CriterionSyntaxError(
                f"window start {t0:g} s must be before its end {t1:g} s (column {open_tok.col})",
                open_tok.col,
            )
        if t0 < 0 or t1 > self.duration_s + 1e-9:
            raise CriterionSyntaxError(
                f"window [{t0:g}, {t1:g}] s must lie inside the run [0, {self.duration_s:g}] s "
                f"(column {open_tok.col})",
                open_tok.col,
            )
        return (t0, t1)

    def _time(self) -> float:
        tok = self.tok
        if tok.kind == "num":
            base = self._number()
        elif self._accept("start"):
            base = 0.0
        elif self._accept("end"):
            base = self.duration_s
        elif self._accept("events"):
            self._expect("[", "'[' after 'events'")
            itok = self.tok
            idx = self._number("an event index")
            if idx != int(idx) or not 0 <= idx < len(self.events):
                raise CriterionSyntaxError(
                    f"no event {itok.text} (column {itok.col}); the scenario has "
                    f"{len(self.events)} event(s)",
                    itok.col,
                )
            self._expect("]")
            self._expect(".")
            start, end = self.events[int(idx)]
            if self._accept("start"):
                base = start
            elif self._accept("end"):
                base = end
            else:
                raise self._err("expected 'start' or 'end' after 'events[i].'")
        else:
            raise self._err("expected a time (number, start, end or events[i].start/end)")
        # offsets: "+ 2" or a signed number token "+2"
        while True:
            if self.tok.text in ("+", "-"):
                sign = 1.0 if self.tok.text == "+" else -1.0
                self.i += 1
                base += sign * abs(self._number("a number of seconds"))
            elif self.tok.kind == "num" and self.tok.text[0] in "+-":
                base += self._number()
            else:
                return base


def parse_criterion(
    text: str, *, duration_s: float, events: Sequence[tuple[float, float]] = ()
) -> Criterion:
    """Parse one criterion; raises :class:`CriterionSyntaxError`."""
    if not text.strip():
        raise CriterionSyntaxError("empty criterion", 1)
    return _Parser(text, duration_s, events).parse()
