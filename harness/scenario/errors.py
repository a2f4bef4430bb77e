"""The one exception type the scenario package raises for bad input."""

from __future__ import annotations


class ScenarioError(Exception):
    """A scenario file that cannot be used, with enough context to fix it.

    Attributes:
        file: path of the scenario file (or ``"<string>"``).
        key: dotted path of the offending value, array indices in brackets
            (``"vehicle.physics_hz"``, ``"criteria[2]"``, ``"events[0].params.label"``), or ``None``
            for file-level problems (unreadable file, bad TOML).
        line, column: 1-based position in the file where known, else ``None``.
        message: what is wrong and what is expected.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str = "<string>",
        key: str | None = None,
        line: int | None = None,
        column: int | None = None,
    ) -> None:
        self.message = message
        self.file = file
        self.key = key
        self.line = line
        self.column = column
        super().__init__(self.one_line())

    def one_line(self) -> str:
        """``file:line:col: key: message`` on one line (what ``sitl run`` prints)."""
        where = self.file
        if self.line is not None:
            where += f":{self.line}"
            if self.column is not None:
                where += f":{self.column}"
        text = f"{where}: "
        if self.key:
            text += f"{self.key}: "
        return text + " ".join(self.message.split())

    def __str__(self) -> str:
        return self.one_line()
