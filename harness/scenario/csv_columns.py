"""Reading the run's CSV logs (truth.csv, controller.csv, step_latency.csv) into
``{column: array}``: a fast path for logs as we write them, a general one (quotes, blank lines,
a truncated last line) and :class:`CsvColumns`, which converts a column when it is first read.

Split off :mod:`harness.scenario.metrics` (which re-exports every name): reading the logs is
its own concern, used also by the runner, the study and the tests.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterator, Mapping, Sequence
from itertools import repeat
from pathlib import Path

import numpy as np


def read_csv_columns(path: Path) -> Mapping[str, np.ndarray]:
    """Read a CSV with a header into ``{column: array}``; tolerates a truncated last line.

    A column is a float array when every entry is a number or empty (empty -> nan), else a
    string array. The result is a read-only mapping (:class:`CsvColumns`) that converts a column
    when it is first read: a 680 s run's truth.csv has ~25k rows x 35 columns, of which the
    metrics and criteria read a handful.
    """
    with open(path, newline="") as fh:
        text = fh.read()
    table = _split_table(text)
    if table is not None:
        return table
    rows = _split_rows(text)
    if not rows:
        return {}
    header = [h.strip() for h in rows[0]]
    width = len(header)
    return CsvColumns(header, [r for r in rows[1:] if len(r) == width])


def _split_table(text: str) -> CsvColumns | None:
    """The fast path of :func:`read_csv_columns` for a log as we write it: two or more columns,
    no quotes, ``\\n`` line ends, no blank line, every row as wide as the header (a last line
    cut off mid-row is dropped, as there). One ``split`` of the whole text, a column is then a
    slice: half the time of splitting row by row. ``None`` for anything else (the general path
    reads it)."""
    if not text or '"' in text or "\0" in text or "\r" in text:
        return None
    lines = text.split("\n")
    header = [h.strip() for h in lines[0].split(",")]
    body = lines[1:]
    if body and body[-1] == "":
        body.pop()  # the final newline
    commas = len(header) - 1
    if commas < 1:
        return None  # a blank line is then a row of one empty field: the general path drops it
    if body and body[-1].count(",") != commas:
        body.pop()  # a truncated last line
    counts = list(map(str.count, body, repeat(",", len(body))))
    if counts.count(commas) != len(counts):
        return None
    flat = ",".join(body).split(",") if body else []
    return CsvColumns(header, flat=flat)


def _split_rows(text: str) -> list[list[str]]:
    """The rows of a CSV text as :func:`csv.reader` gives them (blank lines are ``[]``).

    Our own logs never quote a field: without a quote character a row is ``line.split(",")``,
    several times faster than the csv module; anything with quotes goes through it.
    """
    lines = io.StringIO(text, newline="")
    if '"' in text or "\0" in text:
        return list(csv.reader(lines))
    rows = []
    for line in lines:
        line = line.rstrip("\r\n")
        rows.append(line.split(",") if line else [])
    return rows


class CsvColumns(Mapping[str, np.ndarray]):
    """Read-only ``{column: array}`` of a CSV whose columns are converted on first access.

    Conversion (:func:`_column_array`) is the same as converting every column up front; a
    duplicate column name means the last such column, as in a dict built column by column.
    The table is either ``rows`` (lists of fields) or ``flat``: all fields row after row, every
    row as wide as the header. ``name in columns`` converts nothing.
    """

    def __init__(
        self,
        header: Sequence[str],
        rows: list[list[str]] | None = None,
        *,
        flat: list[str] | None = None,
    ) -> None:
        if (rows is None) == (flat is None):
            raise ValueError("CsvColumns needs either rows or flat")
        self._index = {name: j for j, name in enumerate(header)}
        self._width = len(header)
        self._rows = rows
        self._flat = flat
        self._arrays: dict[str, np.ndarray] = {}

    @property
    def n_rows(self) -> int:
        if self._rows is not None:
            return len(self._rows)
        return len(self._flat or ()) // max(self._width, 1)

    def _raw(self, j: int) -> list[str]:
        if self._flat is not None:
            return self._flat[j :: self._width]
        return [r[j] for r in self._rows or ()]

    def __getitem__(self, name: str) -> np.ndarray:
        arr = self._arrays.get(name)
        if arr is None:
            arr = self._arrays[name] = _column_array(self._raw(self._index[name]))
        return arr

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __iter__(self) -> Iterator[str]:
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)

    def __repr__(self) -> str:
        return f"CsvColumns({list(self._index)}, {self.n_rows} rows)"


def _column_array(raw: list[str]) -> np.ndarray:
    """One CSV column: floats (empty entries nan) if every entry converts, else strings.

    ``map(float, ...)`` converts in C; only a column with an empty or non-numeric entry takes
    the per-entry path.
    """
    try:
        return np.fromiter(map(float, raw), dtype=float, count=len(raw))
    except ValueError:
        pass
    try:
        return np.array([float(v) if v != "" else math.nan for v in raw], dtype=float)
    except ValueError:
        return np.array(raw, dtype=str)
