"""Per-step controller log as CSV, flushed at least once per second of wall time and on close.

The wall clock is used here only to bound what a kill can lose (at most the last second); the
rows themselves carry vehicle time.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import IO


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return f"{v:.7g}"
    return str(v)


#: printf-style field of each value type whose ``%`` formatting equals :func:`_fmt` exactly
#: (``"%.7g"`` also prints nan/inf as ``nan``/``inf``; bool is checked by exact type).
_SPEC = {float: "%.7g", int: "%d", bool: "%d", str: "%s"}
_MAX_FORMATS = 64


class CsvLog:
    """Append rows of a fixed header; ``path=None`` makes a no-op log."""

    def __init__(self, path: str | Path | None, columns: list[str], flush_every_s: float = 1.0):
        self.columns = list(columns)
        self.flush_every_s = flush_every_s
        self.rows = 0
        self._f: IO[str] | None = None
        self._last_flush = time.monotonic()
        # one ``%`` format string per row type signature: a whole row formatted in one C call
        self._formats: dict[tuple[type, ...], str | None] = {}
        if path is not None:
            p = Path(path)
            if p.parent and not p.parent.exists():
                p.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(p, "w", encoding="utf-8", newline="")  # noqa: SIM115 - long-lived
            self._f.write(",".join(self.columns) + "\n")
            self._f.flush()

    def write(self, values: list) -> None:
        if self._f is None:
            return
        key = tuple(map(type, values))
        fmt = self._formats.get(key, "")
        if fmt == "":
            fmt = self._format_for(key)
        if fmt is None:
            self._f.write(",".join(map(_fmt, values)) + "\n")
        else:
            self._f.write(fmt % tuple(values))
        self.rows += 1
        now = time.monotonic()
        if now - self._last_flush >= self.flush_every_s:
            self._f.flush()
            self._last_flush = now

    def _format_for(self, key: tuple[type, ...]) -> str | None:
        spec = _SPEC.get
        fmt = None if None in (specs := [spec(t) for t in key]) else ",".join(specs) + "\n"
        if len(self._formats) < _MAX_FORMATS:
            self._formats[key] = fmt
        return fmt

    def flush_if_due(self) -> None:
        """Flush when the last flush is ``flush_every_s`` of wall time old (call when idle)."""
        if self._f is not None and time.monotonic() - self._last_flush >= self.flush_every_s:
            self.flush()

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()
            self._last_flush = time.monotonic()

    def close(self) -> None:
        if self._f is not None:
            self._f.flush()
            self._f.close()
            self._f = None
